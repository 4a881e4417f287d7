"""Driving over a real pseudo-terminal to the decoding SSC-32 emulator: the pulses on the wire
follow the command within one cycle, never jump beyond the servo's speed, the dead-man stands
the robot, stop ends at a stand, the emergency stop and an unplug end the stream, and a refusal
names the joint."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from app.planning.drive_planner import DriveCommand, DriveFrame
from app.planning.gait import plan
from app.servo.calibration import PlanRefusedError, validate_plan
from app.servo.poses import stand_pose
from app.servo.streamer import StreamState
from tests.support.api_helpers import session_in
from tests.support.browser_helpers import wait_until
from tests.support.servo_emulator import PtyEmulator

RESOLUTION_US = 1.0  # the SSC-32 carries whole microseconds


@pytest.fixture
def driven(tmp_path):
    """A session driving the emulator's pty, with every keyframe it sent recorded in order."""
    session = session_in(tmp_path / "robot")
    sent: list[DriveFrame] = []
    lock = threading.Lock()

    def record(frame: DriveFrame) -> None:
        with lock:
            sent.append(frame)

    with PtyEmulator("ssc32", range(12)) as emulator:
        session.servo.connect("ssc32", emulator.path)
        session.drive.subscribe(record)
        yield session, emulator, sent
        session.servo.disconnect()


def wire(emulator: PtyEmulator) -> np.ndarray:
    """(frames, 12) the pulses the emulator decoded, channels 0-11."""
    return np.array([[f.pulses_us[c] for c in range(12)] for f in emulator.frames])


def keep_touching(session, seconds: float) -> None:
    """A driver holding the command (the browser's pings) for ``seconds``."""
    stop = threading.Event()
    for _ in range(int(seconds / 0.1)):
        session.drive.touch()
        stop.wait(0.1)


def test_pulses_follow_the_command_within_a_cycle_without_jumps(driven):
    session, emulator, sent = driven
    servo_map = session.servo.servo_map
    interval = session.params.keyframe_interval_s
    frames_per_cycle = session.params.keyframes
    session.drive.set_command(DriveCommand(forward_mps=0.1))
    session.drive.start()
    keep_touching(session, 2.5)
    session.drive.set_command(DriveCommand(forward_mps=0.05, yaw_rate_rad_s=0.3))
    changed_at = len(emulator.frames)
    keep_touching(session, 2.5)
    session.drive.stop()
    final = session.servo.wait(10)
    assert final.state is StreamState.DONE, final.error
    assert emulator.wait_frames(final.frames_sent)
    assert emulator.decoder.errors == []
    pulses = wire(emulator)
    wait_until(lambda: len(sent) >= len(pulses), what="every frame delivered")
    assert len(pulses) == final.frames_sent == len(sent)

    # What went out is what the planner made, through the calibration.
    planned = servo_map.angles_to_pulses(np.array([f.joint_angles_rad for f in sent]))
    assert np.abs(pulses - planned).max() <= RESOLUTION_US / 2 + 1e-9
    # No keyframe asks a servo to move faster than it can.
    top_us = servo_map.gain_us_per_rad * session.robot.max_joint_speed_rad_s * interval
    assert np.all(np.abs(np.diff(pulses, axis=0)) <= np.abs(top_us) + RESOLUTION_US)
    # The first keyframe is the stand, and so is the last, four feet down.
    stand = servo_map.angles_to_pulses(stand_pose(session.robot, session.params.body_height_m))
    assert np.abs(pulses[0] - stand).max() <= RESOLUTION_US / 2 + 1e-9
    assert sent[-1].standing and sent[-1].contact.all()
    assert np.abs(pulses[-1] - stand).max() < 15.0  # within the 1 mm stand tolerance

    # Within a cycle of the new command (after its 2-keyframe ramp) the wire carries the offline
    # plan of that command, keyframe for keyframe.
    reference = validate_plan(
        plan(session.params.updated(stride_m=0.05, yaw_rate_rad_s=0.3), session.robot), servo_map
    )
    follows = range(changed_at + frames_per_cycle + 3, changed_at + 2 * frames_per_cycle)
    for i in follows:
        k = sent[i].phase_index % frames_per_cycle
        assert np.abs(pulses[i] - reference.pulses_us[k]).max() <= RESOLUTION_US / 2 + 1e-6, i


def test_the_dead_man_stands_the_robot_and_the_stream_runs_on(driven):
    session, emulator, sent = driven
    session.drive.set_command(DriveCommand(forward_mps=0.1))
    session.drive.start()
    keep_touching(session, 1.0)
    assert not sent[-1].standing
    # The driver goes silent: after 0.5 s the command is dropped, the robot ramps to a stand.
    wait_until(lambda: session.drive.status().deadman_tripped, timeout_s=3, what="dead-man")
    wait_until(lambda: sent and sent[-1].standing, timeout_s=5, what="a stand")
    status = session.drive.status()
    assert status.active and status.standing and status.commanded.forward_mps == 0.0
    assert status.command.forward_mps == 0.1  # the command is kept, not walked
    assert session.servo.status().stream.state is StreamState.STREAMING
    standing_from = len(emulator.frames)
    assert emulator.wait_frames(standing_from + 5)
    held = wire(emulator)[standing_from:]
    assert np.all(held == held[0])  # standing still, the stream holding the pose
    # A fresh command walks again.
    session.drive.set_command(DriveCommand(forward_mps=0.1))
    wait_until(lambda: not sent[-1].standing, timeout_s=3, what="walking again")


def test_the_emergency_stop_and_an_unplug_end_the_drive_stream(driven):
    session, emulator, _ = driven
    session.drive.set_command(DriveCommand(forward_mps=0.1))
    session.drive.start()
    keep_touching(session, 0.5)
    stopped = session.stop()
    assert stopped.state is StreamState.STOPPED
    assert stopped.stop_latency_s is not None
    assert stopped.stop_latency_s < session.params.keyframe_interval_s + 0.05
    assert not session.drive.status().active

    session.drive.start()
    keep_touching(session, 0.3)
    emulator.unplug()
    wait_until(
        lambda: session.servo.status().stream.state is StreamState.ERROR, what="a device error"
    )
    status = session.drive.status()
    assert not status.active and "device error" in status.error


def test_a_calibration_the_stand_leaves_is_refused_naming_the_joint(driven):
    session, emulator, _ = driven
    servo_map = session.servo.servo_map
    stand = servo_map.angles_to_pulses(stand_pose(session.robot, session.params.body_height_m))
    knee_us = stand[8]  # RH_knee, channel 8
    # The calibrated range ends just short of where the stand puts the RH knee.
    neutral = servo_map.neutral_us[8]
    bounds = {"max_us": knee_us - 5.0} if knee_us > neutral else {"min_us": knee_us + 5.0}
    session.servo.set_servo_map(servo_map.with_joint("RH_knee", **bounds))
    with pytest.raises(PlanRefusedError) as refused:
        session.drive.start()
    assert refused.value.joint == "RH_knee" and "RH_knee" in str(refused.value)
    assert not session.drive.status().active
    assert emulator.frames == []  # nothing reached the servos
