"""ServoController, the API the UI and the REST API call: sim by default, serial over a pty."""

from __future__ import annotations

import json
import threading

import numpy as np
import pytest

from app.model.robot import default_robot
from app.planning.gait import GaitParams, plan
from app.servo.backends import BackendError
from app.servo.calibration import CalibrationError, PlanRefusedError, default_servo_map
from app.servo.controller import BACKEND_KINDS, ServoController
from app.servo.poses import stand_pose
from app.servo.streamer import StreamError, StreamState
from tests.support.servo_emulator import PtyEmulator

FAST = GaitParams(stride_m=0.06, period_s=0.5, keyframes=10)  # 50 ms keyframes, feasible


def test_backend_kinds():
    assert BACKEND_KINDS == ("sim", "ssc32", "maestro", "lx16a", "pca9685")


def test_upload_to_the_sim_plays_the_plan_and_shows_its_pose():
    controller = ServoController()
    assert not controller.connected
    with pytest.raises(StreamError, match="not connected"):
        controller.upload(plan(FAST))
    info = controller.connect("sim")
    assert info.connected and info.kind == "sim" and info.protocol == "ssc32"
    gait = plan(FAST)
    controller.upload(gait, cycles=2)
    status = controller.wait(5)
    assert status.state is StreamState.DONE and status.frames_sent == 20
    pose = controller.sim_pose()
    assert pose.frames == 20 and pose.decode_errors == 0
    # After the last move time the servos sit on the last keyframe.
    last = controller.servo_map.angles_to_pulses(gait.joint_angles_rad[-1])
    assert np.allclose(
        pose.target_angles_rad, controller.servo_map.pulses_to_angles(last), atol=2e-3
    )
    report = controller.status().to_dict()
    assert report["stream"]["state"] == "done" and report["stream"]["progress"] == 1.0
    assert report["stream"]["current_frame"] == 9  # the cycle's last keyframe
    assert report["connection"]["kind"] == "sim"
    json.dumps(report)  # fit for a REST answer


def test_stop_from_another_thread_and_relax():
    controller = ServoController()
    controller.connect("sim")
    controller.upload(plan(FAST), cycles=None)
    stopper = threading.Thread(target=controller.stop, kwargs={"relax": True})
    stopper.start()
    stopper.join(5)
    status = controller.status().stream
    assert status.state is StreamState.STOPPED and status.relaxed
    assert controller.sim_pose().relaxed.all()


def test_refusal_names_joint_and_frame_and_sends_nothing():
    controller = ServoController()
    controller.connect("sim")
    controller.set_servo_map(default_servo_map().with_joint("RF_knee", max_us=2100))
    with pytest.raises(PlanRefusedError, match="joint RF_knee"):
        controller.upload(plan())
    assert controller.sim_pose().bytes_received == 0
    with pytest.raises(PlanRefusedError, match="infeasible"):
        controller.upload(plan(GaitParams(period_s=0.2)))
    assert controller.sim_pose().bytes_received == 0


def test_stand_and_calibration_nudges_move_the_servo_live(tmp_path):
    (tmp_path / "robot").mkdir()
    controller = ServoController(robot=default_robot(), robot_dir=tmp_path / "robot")
    controller.connect("sim")
    controller.stand(move_time_s=0.0)
    expected = stand_pose(default_robot())
    assert np.allclose(controller.sim_pose().target_angles_rad, expected, atol=2e-3)

    new_map = controller.nudge("LF_hip", neutral_us=1540, move_time_s=0.0)
    assert new_map.joints["LF_hip"].neutral_us == 1540
    assert controller.sim_pose().pulses_us[0] == pytest.approx(1540)
    controller.nudge("LF_hip", direction=-1, pose=expected, move_time_s=0.0)
    assert controller.servo_map.joints["LF_hip"].direction == -1

    saved = controller.save_servo_map()
    assert saved == tmp_path / "robot" / "servo_map.json"
    assert json.loads(saved.read_text())["joints"]["LF_hip"]["neutral_us"] == 1540
    with pytest.raises(CalibrationError):
        controller.nudge("LF_hip", neutral_us=9000)
    assert controller.servo_map.joints["LF_hip"].neutral_us == 1540  # unchanged


def test_a_bad_file_leaves_the_current_map_and_the_saved_file(tmp_path):
    controller = ServoController()
    path = tmp_path / "servo_map.json"
    controller.save_servo_map(path)
    before = path.read_text()
    bad = tmp_path / "bad.json"
    bad.write_text('{"robot": "x", "joints": {}}')
    current = controller.servo_map
    with pytest.raises(CalibrationError, match="missing joint LF_hip"):
        controller.load_servo_map(bad)
    assert controller.servo_map is current
    assert path.read_text() == before


def test_serial_connect_upload_unplug_reconnect(tmp_path):
    link = tmp_path / "ttyUSB-trotter"
    controller = ServoController()
    with pytest.raises(StreamError, match="needs a serial port"):
        controller.connect("maestro")
    with pytest.raises(BackendError, match="cannot open"):
        controller.connect("maestro", str(tmp_path / "nothing"))
    assert not controller.connected
    emulator = PtyEmulator("maestro", range(12), link=link)
    controller.connect("maestro", str(link), 115200)
    controller.upload(plan(FAST), cycles=None)
    assert emulator.wait_frames(2)
    emulator.unplug()
    status = controller.wait(3)
    assert status.state is StreamState.ERROR and "Input/output error" in status.error
    assert not controller.connected
    assert controller.status().stream.error == status.error
    emulator.close()
    with PtyEmulator("maestro", range(12), link=link) as replugged:
        controller.reconnect()
        controller.upload(plan(FAST), cycles=1)
        assert controller.wait(5).state is StreamState.DONE
        assert replugged.wait_frames(10)
        controller.disconnect()
    assert not controller.connected
