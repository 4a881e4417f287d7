"""Streaming over real pseudo-terminals to an emulator per protocol: frames, timing, e-stop,
unplug, stalls and refusals.

Timing bounds here are functional (frames are spaced at the keyframe interval, a stop lands
within one interval), with generous margins; speed itself is measured in tests/bench/.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from app.planning.gait import plan
from app.servo.backends import SerialBackend
from app.servo.calibration import (
    JOINT_NAMES,
    PlanRefusedError,
    PulseFrames,
    default_lx16a_servo_map,
    default_servo_map,
    validate_plan,
)
from app.servo.protocols import PROTOCOLS, get_protocol
from app.servo.streamer import Streamer, StreamError, StreamState
from tests.servo_emulator import PtyEmulator

INTERVAL_S = 0.02
STOP_MARGIN_S = 0.05  # scheduling slack on a busy machine, on top of one interval


def _map_for(protocol: str):
    return default_lx16a_servo_map() if protocol == "lx16a" else default_servo_map()


def _frames(protocol: str, interval_s: float = INTERVAL_S) -> PulseFrames:
    servo_map = _map_for(protocol)
    planned = validate_plan(plan(), servo_map)
    return PulseFrames(planned.pulses_us, interval_s, servo_map)


def _connect(emulator: PtyEmulator, **options) -> SerialBackend:
    backend = SerialBackend(emulator.path, 115200, **options)
    backend.open()
    return backend


@pytest.mark.parametrize("protocol", sorted(PROTOCOLS))
def test_every_frame_arrives_with_its_channels_pulses_and_spacing(protocol):
    frames = _frames(protocol)
    cycles = 2
    # Real-time on both ends, as the CLI and the designer stream: on a loaded machine (the
    # tests run in two processes) the timing below is the stream's, not the scheduler's.
    with PtyEmulator(protocol, frames.channels, realtime=True) as emulator:
        backend = _connect(emulator)
        streamer = Streamer(backend, get_protocol(protocol), realtime=True)
        streamer.start(frames, cycles)
        status = streamer.wait(10)
        assert status.state is StreamState.DONE
        assert status.frames_sent == status.frames_total == cycles * frames.frames
        assert status.progress == 1.0
        assert emulator.wait_frames(cycles * frames.frames)
        backend.close()
        received = emulator.frames
        assert emulator.decoder.errors == []
    assert len(received) == cycles * frames.frames
    step = get_protocol(protocol).resolution_us
    for k, frame in enumerate(received):
        assert set(frame.pulses_us) == set(frames.channels)
        got = np.array([frame.pulses_us[c] for c in frames.channels])
        assert np.all(np.abs(got - frames.pulses_us[k % frames.frames]) <= step / 2 + 1e-9)
        if protocol != "maestro":  # the Maestro has no move time
            assert frame.move_time_ms == round(INTERVAL_S * 1000)
    times = np.array([frame.time_s for frame in received])
    assert status.stats is not None and status.stats.frames == len(received)
    if status.stats.reanchors == 0:
        # The mean spacing, not the median: on a loaded machine the emulator's reader thread can
        # take frames in bursts, but it cannot change when the first and last ones arrived. A
        # machine loaded enough to make the streamer re-anchor moves the schedule on instead
        # (the drift below says by how much).
        assert (times[-1] - times[0]) / (len(times) - 1) == pytest.approx(INTERVAL_S, rel=0.1)
    # Not faster than the schedule, and as late as the streamer says (its drift includes any
    # re-anchoring a loaded machine forced), give or take a late first frame or a slow read.
    span, scheduled = times[-1] - times[0], (len(received) - 1) * INTERVAL_S
    assert span > scheduled - 2 * INTERVAL_S
    assert span == pytest.approx(scheduled + status.stats.drift_s, abs=2 * INTERVAL_S)


@pytest.mark.parametrize("protocol", sorted(PROTOCOLS))
def test_emergency_stop_lands_within_one_interval_then_relaxes(protocol):
    interval = 0.05
    frames = _frames(protocol, interval)
    with PtyEmulator(protocol, frames.channels, realtime=True) as emulator:  # as above
        backend = _connect(emulator)
        streamer = Streamer(backend, get_protocol(protocol), realtime=True)
        streamer.start(frames, cycles=None)  # until stopped
        assert emulator.wait_frames(4)
        # Stop mid-interval, from a thread other than the one that started the stream.
        time.sleep(interval / 2)
        latency: dict[str, float] = {}

        def press_stop():
            pressed = time.monotonic()
            streamer.stop(relax=True)
            latency["stop_returned"] = time.monotonic() - pressed

        button = threading.Thread(target=press_stop)
        button.start()
        button.join(5)
        assert not streamer.is_streaming
        assert emulator.wait_for(lambda emu: emu.relaxes, 2)
        status = streamer.status()
        sent = status.frames_sent
        time.sleep(3 * interval)  # nothing more may arrive
        backend.close()
        assert len(emulator.frames) == sent
        relax = emulator.relaxes
    assert status.state is StreamState.STOPPED and status.relaxed
    assert status.frames_total is None and status.progress is None
    assert status.stop_latency_s is not None
    assert status.stop_latency_s < interval + STOP_MARGIN_S
    assert latency["stop_returned"] < interval + STOP_MARGIN_S
    relaxed = {channel for command in relax for channel in command.channels}
    assert relaxed == set(frames.channels)
    assert len(relax) == (12 if protocol == "lx16a" else 1)  # LX-16A: one unload per servo
    assert relax[0].time_s >= emulator.frames[-1].time_s


def test_unplug_mid_stream_stops_cleanly_and_the_device_can_be_reconnected(tmp_path):
    link = tmp_path / "ttyTROTTER0"  # a stable name, as udev gives a USB adapter
    frames = _frames("ssc32")
    emulator = PtyEmulator("ssc32", frames.channels, link=link)
    backend = _connect(emulator)
    streamer = Streamer(backend, get_protocol("ssc32"))
    streamer.start(frames, cycles=None)
    assert emulator.wait_frames(3)
    emulator.unplug()
    status = streamer.wait(2)
    assert not streamer.is_streaming  # the thread ended
    assert status.state is StreamState.ERROR
    assert "Input/output error" in status.error and "device error" in status.error
    assert not backend.is_open
    with pytest.raises(StreamError, match="not connected"):
        streamer.start(frames)
    emulator.close()

    with PtyEmulator("ssc32", frames.channels, link=link) as replugged:
        backend.open()
        streamer.start(frames, cycles=1)
        assert streamer.wait(5).state is StreamState.DONE
        assert replugged.wait_frames(frames.frames)
        assert len(replugged.frames) == frames.frames
        backend.close()


def test_a_stalled_device_times_out_instead_of_hanging():
    servo_map = default_servo_map()
    fast = PulseFrames(validate_plan(plan(), servo_map).pulses_us, 0.0005, servo_map)
    with PtyEmulator("ssc32", fast.channels) as emulator:
        emulator.stall()
        backend = _connect(emulator, write_timeout_s=0.2)
        streamer = Streamer(backend, get_protocol("ssc32"))
        streamer.start(fast, cycles=None)
        status = streamer.wait(20)
        assert not streamer.is_streaming
        assert status.state is StreamState.ERROR
        assert "Write timeout" in status.error
        assert not backend.is_open


def test_out_of_range_refusal_sends_zero_bytes():
    servo_map = default_servo_map().with_joint("LH_knee", max_us=2100)
    with PtyEmulator("ssc32", servo_map.channels) as emulator:
        backend = _connect(emulator)
        streamer = Streamer(backend, get_protocol("ssc32"))
        with pytest.raises(PlanRefusedError, match=r"frame \d+ \(t=.*joint LH_knee"):
            streamer.start(validate_plan(plan(), servo_map))
        time.sleep(0.1)
        assert emulator.bytes_received == 0
        assert not streamer.is_streaming
        backend.close()


def test_a_pulse_the_protocol_cannot_carry_is_refused_before_any_byte():
    # The calibration allows 2600 µs, but the LX-16A's positions end at 2500 µs.
    servo_map = default_lx16a_servo_map()
    for name in ("RH_knee", "LH_knee"):
        servo_map = servo_map.with_joint(name, neutral_us=1500, max_us=2700)
    frames = validate_plan(plan(), servo_map)
    positions = np.round((frames.pulses_us - 500) / 2)
    frame, column = (int(v) for v in np.argwhere(positions > 1000)[0])  # row-major: first
    joint = JOINT_NAMES[column]
    assert frame > 0 and joint.endswith("_knee")
    with PtyEmulator("lx16a", servo_map.channels) as emulator:
        backend = _connect(emulator)
        streamer = Streamer(backend, get_protocol("lx16a"))
        with pytest.raises(PlanRefusedError, match=f"frame {frame}, joint {joint}: LX-16A") as info:
            streamer.start(frames)
        assert (info.value.frame, info.value.joint) == (frame, joint)
        time.sleep(0.1)
        assert emulator.bytes_received == 0
        backend.close()


def test_poses_are_sent_validated_and_not_while_streaming():
    servo_map = default_servo_map()
    frames = _frames("ssc32", 0.05)
    pose = PulseFrames(np.full((1, 12), 1600.0), 0.3, servo_map)
    with PtyEmulator("ssc32", servo_map.channels) as emulator:
        backend = _connect(emulator)
        streamer = Streamer(backend, get_protocol("ssc32"))
        streamer.send_pose(pose, move_time_s=0.3)
        assert emulator.wait_frames(1)
        assert emulator.frames[0].pulses_us == dict.fromkeys(range(12), 1600.0)
        assert emulator.frames[0].move_time_ms == 300
        streamer.start(frames, cycles=None)
        with pytest.raises(StreamError, match="streaming"):
            streamer.send_pose(pose)
        with pytest.raises(StreamError, match="already streaming"):
            streamer.start(frames)
        streamer.stop()
        streamer.relax(servo_map.channels)
        assert emulator.wait_for(lambda emu: emu.relaxes)
        assert streamer.status().relaxed
        backend.close()
    with pytest.raises(TypeError):
        streamer.send_pose(np.full(12, 1500.0))
