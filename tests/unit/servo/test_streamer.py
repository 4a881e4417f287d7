"""Streaming over real pseudo-terminals to an emulator per protocol: frames, timing, e-stop,
unplug, stalls and refusals.

Timing bounds here are functional (frames are spaced at the keyframe interval, a stop lands
within one interval), with generous margins; speed itself is measured in tests/bench/.
"""

from __future__ import annotations

import os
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
from app.servo.streamer import (
    Streamer,
    StreamError,
    StreamState,
    StreamStatus,
    TimingStats,
    timing_stats,
)
from tests.support.servo_emulator import PtyEmulator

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


# --- found untested by a mutation run -------------------------------------------------------------
# What the streamer promises beyond the stream itself, found untested by a mutation run
# (tests/mutation): a pose refused naming its joint, a device error during a pose, the idle
# status, real-time only when asked, a pose's default move time, ``wait`` honouring its timeout,
# and the timing summary in milliseconds. Real pseudo-terminals with the emulator throughout.


def _open(emulator: PtyEmulator) -> SerialBackend:
    backend = SerialBackend(emulator.path, 115200)
    backend.open()
    return backend


def test_a_pose_the_protocol_cannot_carry_is_refused_as_a_pose_naming_the_joint():
    servo_map = default_lx16a_servo_map().with_joint("RF_knee", max_us=2700.0)
    pulses = servo_map.neutral_us.copy()
    pulses[5] = 2600.0  # in the calibration, past the LX-16A's 2500 µs
    pose = PulseFrames(pulses, 0.5, servo_map)
    with PtyEmulator("lx16a", servo_map.channels) as emulator:
        backend = _open(emulator)
        streamer = Streamer(backend, get_protocol("lx16a"))
        with pytest.raises(
            PlanRefusedError, match=r"^refused before sending: pose, joint RF_knee: "
        ):
            streamer.send_pose(pose)
        time.sleep(0.1)
        assert emulator.bytes_received == 0
        backend.close()


def test_a_pose_needs_one_validated_frame():
    servo_map = default_servo_map()
    two = PulseFrames(np.tile(servo_map.neutral_us, (2, 1)), 0.5, servo_map)
    streamer = Streamer(SerialBackend("/dev/null", 115200), get_protocol("ssc32"))
    with pytest.raises(TypeError, match=r"^send_pose\(\) takes a validated one-frame PulseFrames$"):
        streamer.send_pose(two)


def test_a_pose_is_not_relaxed_uses_half_a_second_and_is_what_stop_relaxes():
    servo_map = default_servo_map()
    pose = PulseFrames(servo_map.neutral_us, 0.5, servo_map)
    with PtyEmulator("ssc32", servo_map.channels) as emulator:
        backend = _open(emulator)
        streamer = Streamer(backend, get_protocol("ssc32"))
        streamer.send_pose(pose)
        assert emulator.wait_frames(1)
        assert emulator.frames[0].move_time_ms == 500
        assert streamer.status().relaxed is False
        status = streamer.stop(relax=True)  # nothing streams: relaxes what the pose drove
        assert emulator.wait_for(lambda emu: emu.relaxes)
        assert status.relaxed is True
        assert {c for command in emulator.relaxes for c in command.channels} == set(range(12))
        backend.close()


def test_a_device_error_during_a_pose_or_relax_is_a_stream_error_and_closes_the_link():
    servo_map = default_servo_map()
    pose = PulseFrames(servo_map.neutral_us, 0.5, servo_map)
    emulator = PtyEmulator("ssc32", servo_map.channels)
    backend = _open(emulator)
    streamer = Streamer(backend, get_protocol("ssc32"))
    emulator.unplug()
    with pytest.raises(StreamError, match=r"^device error: .*Input/output error") as info:
        streamer.send_pose(pose)
    assert streamer.status().error == str(info.value)
    assert not backend.is_open
    with pytest.raises(StreamError, match=r"^not connected$"):
        streamer.relax(servo_map.channels)
    emulator.close()


def test_poses_and_relax_are_refused_while_streaming():
    servo_map = default_servo_map()
    frames = PulseFrames(np.tile(servo_map.neutral_us, (4, 1)), 0.05, servo_map)
    with PtyEmulator("ssc32", servo_map.channels) as emulator:
        backend = _open(emulator)
        streamer = Streamer(backend, get_protocol("ssc32"))
        streamer.start(frames, cycles=None)
        with pytest.raises(StreamError, match=r"^streaming: stop first$"):
            streamer.relax(servo_map.channels)
        streamer.stop()
        backend.close()


def test_the_idle_status_is_nothing_sent_and_nothing_relaxed():
    status = Streamer.idle_status()
    assert status == StreamStatus(
        state=StreamState.IDLE,
        frames_sent=0,
        frames_total=0,
        cycle_frames=0,
        stats=None,
        error=None,
        stop_latency_s=None,
        relaxed=False,
        realtime=False,
    )
    assert status.state is StreamState.IDLE and status.relaxed is False
    assert status.progress is None and status.current_frame is None


def test_a_stream_not_asked_to_run_real_time_does_not():
    servo_map = default_servo_map()
    frames = PulseFrames(np.tile(servo_map.neutral_us, (3, 1)), 0.01, servo_map)
    with PtyEmulator("ssc32", servo_map.channels) as emulator:
        backend = _open(emulator)
        streamer = Streamer(backend, get_protocol("ssc32"), realtime=False)
        streamer.start(frames, cycles=1)
        status = streamer.wait(5)
        assert status.state is StreamState.DONE
        assert status.realtime is False
        backend.close()


@pytest.mark.skipif(os.geteuid() != 0, reason="real-time scheduling needs the privilege")
def test_a_stream_asked_to_run_real_time_does_where_permitted():
    servo_map = default_servo_map()
    frames = PulseFrames(np.tile(servo_map.neutral_us, (3, 1)), 0.01, servo_map)
    with PtyEmulator("ssc32", servo_map.channels) as emulator:
        backend = _open(emulator)
        streamer = Streamer(backend, get_protocol("ssc32"), realtime=True)
        streamer.start(frames, cycles=1)
        assert streamer.wait(5).realtime is True
        backend.close()


def test_wait_returns_at_its_timeout_while_the_stream_goes_on():
    servo_map = default_servo_map()
    frames = PulseFrames(np.tile(servo_map.neutral_us, (4, 1)), 0.05, servo_map)
    with PtyEmulator("ssc32", servo_map.channels) as emulator:
        backend = _open(emulator)
        streamer = Streamer(backend, get_protocol("ssc32"))
        streamer.start(frames, cycles=None)
        try:
            status = streamer.wait(0.2)
            assert status.state is StreamState.STREAMING
            assert streamer.is_streaming
        finally:
            streamer.stop()
            backend.close()


def test_the_timing_summary_is_in_milliseconds():
    stats = TimingStats(
        frames=10,
        interval_s=0.02,
        lateness_p50_s=0.00011,
        lateness_p99_s=0.00031,
        lateness_max_s=0.0012,
        drift_s=-0.00012,
        reanchors=1,
        write_max_s=0.0045,
        elapsed_s=0.18,
    )
    assert stats.summary() == (
        "lateness p50 0.110 ms, p99 0.310 ms, max 1.200 ms; drift -0.120 ms over 0.180 s; "
        "1 re-anchors; longest write 4.500 ms"
    )


class _TimedBackend(SerialBackend):
    """A serial port that notes when each write began (on the streamer's own clock)."""

    def __init__(self, port: str) -> None:
        super().__init__(port, 115200)
        self.write_starts_s: list[float] = []

    def write(self, data: bytes) -> None:
        self.write_starts_s.append(time.monotonic())
        super().write(data)


def test_a_stream_keeps_its_schedule_and_reports_its_timing():
    servo_map = default_servo_map()
    interval = 0.02
    frames = PulseFrames(np.tile(servo_map.neutral_us, (10, 1)), interval, servo_map)
    with PtyEmulator("ssc32", servo_map.channels) as emulator:
        backend = _TimedBackend(emulator.path)
        backend.open()
        # Real-time where permitted, so that a busy machine adds no late wake-ups of its own.
        streamer = Streamer(backend, get_protocol("ssc32"), realtime=True)
        streamer.start(frames)  # one cycle by default
        status = streamer.wait(10)
        assert emulator.wait_frames(10)
        backend.close()
    assert status.state is StreamState.DONE and status.error is None
    assert status.frames_sent == status.frames_total == 10 and status.cycle_frames == 10
    starts = np.array(backend.write_starts_s)
    assert len(starts) == 10
    gaps = np.diff(starts)
    stats = status.stats
    assert stats is not None and stats.frames == 10 and stats.interval_s == interval
    assert 0.0 <= stats.lateness_p50_s <= stats.lateness_p99_s <= stats.lateness_max_s
    assert 0.0 < stats.write_max_s < interval
    # Drift and elapsed time are the last write's start against the schedule and the first.
    assert stats.elapsed_s == pytest.approx(starts[-1] - starts[0], abs=2e-3)
    assert stats.drift_s == pytest.approx(stats.elapsed_s - 9 * interval, abs=1e-9)
    if stats.reanchors == 0:  # no frame was more than an interval late: the schedule held
        assert gaps.min() > 0.25 * interval, np.round(gaps * 1e3, 2)
        assert stats.lateness_max_s <= interval
        assert stats.elapsed_s == pytest.approx(9 * interval, abs=interval)


def test_timing_stats_from_the_raw_samples():
    late = np.array([0.001, 0.002, 0.003, 0.004, 0.010])
    writes = [0.0005, 0.0001, 0.0003, 0.0002, 0.0004]
    stats = timing_stats(late, writes, drift_s=0.004, elapsed_s=0.09, interval_s=0.02)
    assert stats == TimingStats(
        frames=5,
        interval_s=0.02,
        lateness_p50_s=0.003,
        lateness_p99_s=pytest.approx(float(np.percentile(late, 99))),
        lateness_max_s=0.010,
        drift_s=0.004,
        reanchors=0,
        write_max_s=0.0005,
        elapsed_s=0.09,
    )
    assert stats.lateness_p99_s < 0.010  # the 99th percentile, not the maximum
    window = timing_stats(late[:1], writes[:1], 0.0, 0.0, 0.02, 2, frames=7, lateness_max_s=0.5)
    assert (window.frames, window.reanchors, window.lateness_max_s) == (7, 2, 0.5)
    assert window.lateness_p50_s == window.lateness_p99_s == 0.001
    empty = timing_stats(np.array([]), np.array([]), 0.0, 0.0, 0.02)
    assert (empty.frames, empty.lateness_p50_s, empty.lateness_p99_s) == (0, 0.0, 0.0)
    assert (empty.lateness_max_s, empty.write_max_s) == (0.0, 0.0)


def test_a_new_streamer_is_idle_and_a_restart_forgets_the_last_stream():
    servo_map = default_servo_map()
    frames = PulseFrames(np.tile(servo_map.neutral_us, (3, 1)), 0.05, servo_map)
    with PtyEmulator("ssc32", servo_map.channels) as emulator:
        backend = _open(emulator)
        assert Streamer(backend, get_protocol("ssc32")).realtime is False
        # Real-time where permitted, so that a busy machine forces no re-anchoring.
        streamer = Streamer(backend, get_protocol("ssc32"), realtime=True)
        assert streamer.status() == Streamer.idle_status()
        streamer.start(frames, cycles=None)
        assert emulator.wait_frames(2)
        names = {thread.name: thread.daemon for thread in threading.enumerate()}
        assert names.get("trotter-servo-stream") is True  # never holds the process open
        first = streamer.stop(relax=True)
        assert first.state is StreamState.STOPPED and first.relaxed
        assert first.stop_latency_s is not None
        streamer.start(frames, cycles=2)
        again = streamer.wait(5)
        assert again.state is StreamState.DONE
        assert (again.frames_sent, again.frames_total, again.cycle_frames) == (6, 6, 3)
        assert again.relaxed is False and again.error is None and again.stop_latency_s is None
        assert again.stats is not None
        if again.realtime:
            assert again.stats.reanchors == 0
        assert again.stats.lateness_max_s < 0.5  # measured afresh, not a value left over
        stopped = streamer.stop()  # a stop after the end relaxes nothing unless asked
        assert stopped.relaxed is False
        time.sleep(0.05)
        assert len(emulator.relaxes) == 1
        backend.close()


def test_the_status_as_data_has_every_field():
    status = StreamStatus(
        state=StreamState.ERROR,
        frames_sent=5,
        frames_total=10,
        cycle_frames=4,
        stats=timing_stats(np.array([0.001]), np.array([0.0002]), 0.0, 0.08, 0.02),
        error="device error after 5 frames: gone",
        stop_latency_s=None,
        relaxed=True,
        realtime=True,
    )
    data = status.to_dict()
    assert data == {
        "state": "error",
        "frames_sent": 5,
        "frames_total": 10,
        "cycle_frames": 4,
        "progress": 0.5,
        "current_frame": 0,
        "stats": status.stats.to_dict(),
        "error": "device error after 5 frames: gone",
        "stop_latency_s": None,
        "relaxed": True,
        "realtime": True,
    }
    assert data["stats"]["frames"] == 1
    assert Streamer.idle_status().to_dict()["stats"] is None
