"""The designer's scene pieces, without a browser: the fast URDF update and the chart data."""

from __future__ import annotations

import numpy as np
import pytest
import viser
import viser.transforms as tf
from viser.extras import ViserUrdf

from app.model.robot import default_robot, load_robot
from app.planning.gait import GaitParams, plan, pose_at
from app.ui.fast_urdf import FastViserUrdf
from app.ui.plots import _with_now, sample_cycle
from app.ui.scene import RobotScene, ScenePose, loop_cycles
from tests.support.browser_helpers import free_port
from tests.support.urdf_factory import SYNTHETIC_ROBOTS, write_robot
from tests.unit.planning.test_gait_general import sensible_gait


def test_fast_urdf_update_matches_viser_urdf():
    robot = default_robot()
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        stock = ViserUrdf(server, robot.urdf_path, root_node_name="/stock")
        fast = FastViserUrdf(server, robot.urdf_path, root_node_name="/fast")
        rng = np.random.default_rng(7)
        for _ in range(20):
            cfg = rng.uniform(-2.0, 2.0, 12)
            stock.update_cfg(cfg)
            fast.update_cfg(cfg)
            for a, b in zip(stock._joint_frames, fast._joint_frames, strict=True):
                assert abs(abs(np.dot(a.wxyz, b.wxyz)) - 1.0) < 1e-12  # same rotation (±q)
                np.testing.assert_allclose(a.position, b.position, atol=1e-12)
    finally:
        server.stop()


def test_time_marker_is_a_vertical_line_at_t():
    curves = sample_cycle(GaitParams(), default_robot())
    t = 0.37
    data = _with_now(curves.times_s, curves.joint_deg, t)
    x, marker = data[0], data[-1]
    assert len(data) == 12 + 2
    assert np.all(np.diff(x) >= 0)  # uPlot needs sorted x
    at_t = np.nonzero(x == t)[0]
    assert len(at_t) == 3 and marker[at_t].tolist() == [0.0, 1.0, 0.0]
    assert np.count_nonzero(marker) == 1
    for series, original in zip(data[1:-1], curves.joint_deg.T, strict=True):
        np.testing.assert_allclose(series[at_t], np.interp(t, curves.times_s, original))


def test_preview_walks_about_half_a_metre_then_loops():
    assert loop_cycles(GaitParams(stride_m=0.1)) == 5
    assert loop_cycles(GaitParams(stride_m=0.0)) == 1
    assert loop_cycles(GaitParams(stride_m=0.01)) == 12


def test_a_turn_on_the_spot_is_previewed_for_about_a_quarter_turn():
    assert loop_cycles(GaitParams(stride_m=0.0, yaw_rate_rad_s=0.5)) == 3  # 1.5 rad
    assert loop_cycles(GaitParams(stride_m=0.0, yaw_rate_rad_s=-0.2)) == 8
    # Walking far enough already: the walk length decides.
    assert loop_cycles(GaitParams(stride_m=0.1, yaw_rate_rad_s=0.5)) == 5


def _drawn_feet(scene: RobotScene, robot, start: np.ndarray) -> np.ndarray:
    """(4, 3) the drawn robot's foot points in the frame of the 4×4 pose ``start``, composed
    through the URDF root's frame and each joint's frame the scene holds."""
    urdf = scene.urdf
    frames = dict(zip([j.name for j in urdf._joint_map_values], urdf._joint_frames, strict=False))
    root = urdf._urdf.base_link
    if urdf.root_frame is not None:
        start = start @ _pose_matrix(urdf.root_frame)
    feet = []
    for i in range(4):
        pose = start.copy()
        chain = []
        link = robot.foot_links[i]
        while link != root:
            joint = next(j for j in urdf._urdf.robot.joints if j.child == link)
            chain.append(joint)
            link = joint.parent
        for joint in reversed(chain):
            pose = pose @ _pose_matrix(frames[joint.name])
        feet.append((pose @ np.append(robot.foot_points_m[i], 1.0))[:3])
    return np.array(feet)


def _world_feet(scene: RobotScene, robot) -> np.ndarray:
    """Where the drawn robot's four foot points are in the scene, composed through every
    frame from ``/robot`` down: the body frame, the URDF root, each joint."""
    return _drawn_feet(scene, robot, _pose_matrix(scene.base))


@pytest.mark.parametrize("treadmill", [False, True])
def test_the_drawn_body_turns_and_moves_with_a_turning_plan(treadmill):
    """The body frame follows the plan's heading and position, so every drawn foot lands on
    the plan's world foot; the commanded and planned body paths are the plan's arc."""
    robot = default_robot()
    params = GaitParams(stride_m=0.06, lateral_stride_m=0.02, yaw_rate_rad_s=0.5)
    gait = plan(params, robot)
    assert gait.feasible
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        scene = RobotScene(server, robot)
        scene.show_plan(params, frozenset())
        for k in (0, 7, gait.frames - 1):
            yaw = float(gait.body_yaw_rad[k])
            scene.set_pose(
                ScenePose(
                    gait.body_world_m[k],
                    gait.joint_angles_rad[k],
                    gait.feet_world_m[k],
                    gait.contact[k],
                    body_yaw_rad=yaw,
                ),
                treadmill,
            )
            drawn_yaw = tf.SO3(np.asarray(scene.base.wxyz)).as_rpy_radians().yaw
            assert drawn_yaw == pytest.approx(yaw, abs=1e-9)
            expected = gait.feet_world_m[k].copy()
            if treadmill:  # the ground (/world) slides back under a body kept at the origin
                expected[:, :2] -= gait.body_world_m[k, :2]
                np.testing.assert_allclose(scene.world.position[:2], -gait.body_world_m[k, :2])
            np.testing.assert_allclose(_world_feet(scene, robot), expected, atol=1e-6)
        assert gait.body_yaw_rad[-1] > 0.4  # it really turned
        # Both paths start at the origin and follow the arc (no sway: they agree).
        cycles = loop_cycles(params)
        end_xy = pose_at(params, robot, cycles * params.period_s).body_world_m[0, :2]
        for path in (scene.commanded_path, scene.planned_path):
            points = np.asarray(path.points)
            np.testing.assert_allclose(points[0, 0, :2], 0.0, atol=1e-7)
            np.testing.assert_allclose(points[-1, 1, :2], end_xy, atol=1e-6)
        # The arc turns left: it leaves the straight line along +x.
        assert np.asarray(scene.planned_path.points)[-1, 1, 1] > 0.05
    finally:
        server.stop()


def _pose_matrix(handle) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = tf.SO3(np.asarray(handle.wxyz, dtype=float)).as_matrix()
    pose[:3, 3] = handle.position
    return pose


@pytest.mark.parametrize("name", sorted(SYNTHETIC_ROBOTS))
def test_the_scene_draws_a_synthetic_robots_feet_where_the_plan_puts_them(tmp_path, name):
    """The URDF drawn in the body frame (its root turned by base_rotation) with the plan's
    joints under the URDF's names: every foot frame lands on the planned foot."""
    robot = load_robot(write_robot(tmp_path / name, SYNTHETIC_ROBOTS[name]))
    gait = plan(sensible_gait(robot), robot)
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        # Switched to from the built-in robot, and to it from another turned one: the old
        # URDF and its root frame go, the new ones come.
        scene = RobotScene(server, default_robot())
        other = "spot" if name == "anymal" else "anymal"
        scene.set_robot(load_robot(write_robot(tmp_path / other, SYNTHETIC_ROBOTS[other])))
        scene.set_robot(robot)
        scene.show_plan(gait.params, frozenset({"LF"}))
        assert scene.red_legs == {"LF"}
        turned = not np.array_equal(robot.root_in_body, np.eye(4))
        assert (scene.urdf.root_frame is not None) == turned
        assert turned == (SYNTHETIC_ROBOTS[name].forward != "+x")
        for k in (0, gait.frames // 3):
            angles = gait.joint_angles_rad[k]
            scene.set_pose(
                ScenePose(np.zeros(3), angles, gait.feet_world_m[k], gait.contact[k]), True
            )
            # In the body frame: the URDF root's frame (turned or not), then each joint.
            feet = _drawn_feet(scene, robot, np.eye(4))
            for i in range(4):
                np.testing.assert_allclose(feet[i], gait.feet_body_m[k, i], atol=1e-6)
    finally:
        server.stop()
