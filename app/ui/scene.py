"""The designer's 3D scene: ground grid, the URDF robot (viser's ViserUrdf), foot paths with the
keyframe samples, contact markers, the support line, the commanded and planned body paths, and
infeasible legs drawn in red.

Scene layout: ``/world`` holds everything fixed to the ground; ``/robot`` is the body frame,
placed at the body's position and turned by its heading (yaw about z). In treadmill mode
``/world`` slides back under a robot that stays at the origin (still turning with its heading).
The grid follows a robot that drives off it, in whole grid sections, so its lines stay put.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import viser

from app.model.geometry import LEGS, Robot
from app.planning.body_path import body_pose
from app.planning.gait import GaitParams, pose_at
from app.ui.frame_poses import send_orientations, send_positions

LEG_COLORS = np.array(
    [[31, 119, 180], [255, 127, 14], [44, 160, 44], [148, 103, 189]], dtype=np.uint8
)
CONTACT_COLOR = (20, 200, 90)
PROBLEM_COLOR = (230, 30, 30)
COMMANDED_PATH_COLOR = (120, 120, 120)
PLANNED_PATH_COLOR = (200, 30, 160)
PATH_SAMPLES_PER_CYCLE = 60
# The preview walks this far, or turns this much, then starts over at the origin.
WALK_LENGTH_M = 0.5
TURN_ANGLE_RAD = np.pi / 2
MAX_LOOP_CYCLES = 12
GRID_POSITION_M = np.array([0.25, 0.0, 0.0])
GRID_SECTION_M = 0.25
# The body paths are drawn on the ground, just above the grid so they are not hidden in it.
PATH_HEIGHT_M = 0.002


def loop_cycles(params: GaitParams) -> int:
    """How many cycles the preview walks before it starts over: about ``WALK_LENGTH_M`` of
    travel, and for a turn also about ``TURN_ANGLE_RAD`` of heading, so turning on the spot
    is seen turning."""
    travel_m = float(np.hypot(params.stride_m, params.lateral_stride_m))  # backward walks too
    turn_rad = abs(params.yaw_rate_rad_s) * params.period_s
    wanted = max(
        WALK_LENGTH_M / travel_m if travel_m > 0 else 0.0,
        TURN_ANGLE_RAD / turn_rad if turn_rad > 0 else 0.0,
    )
    if wanted <= 0:
        return 1
    return int(np.clip(round(wanted), 1, MAX_LOOP_CYCLES))


def yaw_quaternion(yaw_rad: float) -> np.ndarray:
    """The (w, x, y, z) quaternion of a turn by ``yaw_rad`` about +z."""
    return np.array([np.cos(0.5 * yaw_rad), 0.0, 0.0, np.sin(0.5 * yaw_rad)])


def polyline_segments(points_m: np.ndarray) -> np.ndarray:
    """(n, 3) points as (n - 1, 2, 3) line segments, each point joined to the next; a single
    point (or none) gives one zero-length segment, which viser draws as nothing."""
    points = np.asarray(points_m, dtype=np.float32).reshape(-1, 3)
    if len(points) < 2:
        start = points[:1] if len(points) else np.zeros((1, 3), dtype=np.float32)
        return np.stack((start, start), axis=1)
    return np.stack((points[:-1], points[1:]), axis=1)


def on_ground(xy_m: np.ndarray) -> np.ndarray:
    """(n, 2) ground positions as (n, 3) points just above the grid."""
    xy = np.asarray(xy_m, dtype=float).reshape(-1, 2)
    return np.column_stack((xy, np.full(len(xy), PATH_HEIGHT_M)))


@dataclass
class ScenePose:
    """One displayed instant: what ``RobotScene.set_pose`` draws."""

    body_world_m: np.ndarray  # (3,)
    joint_angles_rad: np.ndarray  # (4, 3)
    feet_world_m: np.ndarray  # (4, 3)
    contact: np.ndarray  # (4,) bool
    body_yaw_rad: float = 0.0  # heading in the world, about +z


class RobotScene:
    """All scene nodes of one robot preview, created once and updated in place."""

    def __init__(self, server: viser.ViserServer, robot: Robot) -> None:
        self.server = server
        self.robot = robot
        server.scene.set_up_direction("+z")
        self.world = server.scene.add_frame("/world", show_axes=False)
        self.grid = server.scene.add_grid(
            "/world/grid",
            width=2.0,
            height=0.8,
            cell_size=0.05,
            section_size=0.25,
            position=(0.25, 0.0, 0.0),
            plane_opacity=0.25,
        )
        self.paths = server.scene.add_line_segments(
            "/world/foot_paths", np.zeros((1, 2, 3)), (0, 0, 0), thickness=0.0025
        )
        self.keyframes = server.scene.add_point_cloud(
            "/world/keyframes",
            np.zeros((1, 3)),
            np.zeros((1, 3), dtype=np.uint8),
            point_size=0.0045,
            point_shape="circle",
        )
        self.contacts = [
            server.scene.add_icosphere(
                f"/world/contact/{leg}", radius=0.012, color=CONTACT_COLOR, visible=False
            )
            for leg in LEGS
        ]
        self.support = server.scene.add_line_segments(
            "/world/support_line", np.zeros((1, 2, 3)), CONTACT_COLOR, thickness=0.004
        )
        # Where the velocity command alone takes the body (the arc of section 4.2's constant
        # twist), and where the plan really takes it (with the sway, or the drive's ramps).
        self.commanded_path = server.scene.add_line_segments(
            "/world/body_path/commanded",
            np.zeros((1, 2, 3)),
            COMMANDED_PATH_COLOR,
            thickness=0.003,
        )
        self.planned_path = server.scene.add_line_segments(
            "/world/body_path/planned", np.zeros((1, 2, 3)), PLANNED_PATH_COLOR, thickness=0.004
        )
        self.base = server.scene.add_frame("/robot", show_axes=False)
        self._add_urdf(robot)
        self._shown_contact: np.ndarray | None = None
        self._shown_treadmill: bool | None = None

    def _add_urdf(self, robot: Robot) -> None:
        """The robot's URDF under ``/robot``, and a red copy of each leg mesh."""
        from app.ui.fast_urdf import add_robot_urdf  # imports trimesh: after the page is up

        server = self.server
        self.urdf = add_robot_urdf(server, robot, "/robot")
        self._cfg_index = self.urdf.cfg_index(list(robot.urdf_joint_names))
        # An infeasible leg swaps its meshes for red copies of them, hung from the same link
        # frames, so it is red in whatever pose it is drawn.
        self.leg_meshes: dict[str, list[viser.SceneNodeHandle]] = {}
        self.red_leg_meshes: dict[str, list[viser.SceneNodeHandle]] = {}
        for leg, meshes in self.urdf.leg_meshes(robot.urdf_joint_names[0::3]).items():
            self.leg_meshes[leg] = [handle for handle, _ in meshes]
            self.red_leg_meshes[leg] = [
                server.scene.add_mesh_simple(
                    f"{handle.name}_infeasible",
                    drawn.vertices,
                    drawn.faces,
                    color=PROBLEM_COLOR,
                    visible=False,
                )
                for handle, drawn in meshes
            ]
        self._red_legs: frozenset[str] = frozenset()

    def set_robot(self, robot: Robot) -> None:
        """Draw ``robot`` from now on: its URDF, meshes and red leg copies replace the old ones
        (``show_plan`` then colours its infeasible legs)."""
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Attempted to remove already removed node")
            for handles in self.red_leg_meshes.values():
                for handle in handles:
                    handle.remove()
        from app.ui.fast_urdf import remove_urdf

        remove_urdf(self.urdf)
        self._add_urdf(robot)
        self.robot = robot  # last: whoever sees the new robot sees its URDF drawn
        self._shown_contact = None

    def show_plan(self, params: GaitParams, infeasible_legs: frozenset[str]) -> None:
        """Redraw what depends on the gait only: foot paths, keyframe dots, problem legs."""
        cycles = loop_cycles(params)
        samples = PATH_SAMPLES_PER_CYCLE * cycles
        fine = pose_at(params, self.robot, np.linspace(0, cycles * params.period_s, samples + 1))
        feet = fine.feet_world_m  # (samples + 1, 4, 3)
        segments = np.stack((feet[:-1], feet[1:]), axis=2).reshape(-1, 2, 3)
        colors = np.broadcast_to(LEG_COLORS[None, :, None, :], (samples, 4, 2, 3)).reshape(-1, 2, 3)
        key_times = np.arange(params.keyframes * cycles) * params.keyframe_interval_s
        keys = pose_at(params, self.robot, key_times).feet_world_m  # (K, 4, 3)
        self.paths.points = segments.astype(np.float32)
        self.paths.colors = np.ascontiguousarray(colors)
        self.keyframes.points = keys.reshape(-1, 3).astype(np.float32)
        self.keyframes.colors = np.ascontiguousarray(
            np.broadcast_to(LEG_COLORS, keys.shape).reshape(-1, 3)
        )
        fine_times = fine.times_s
        commanded_xy, _ = body_pose(
            params.body_speed_mps, params.lateral_speed_mps, params.yaw_rate_rad_s, fine_times
        )
        self.show_body_paths(commanded_xy, fine.body_world_m[:, :2])
        self.show_foot_paths(True)
        self._shown_contact = None
        red = frozenset(infeasible_legs) & frozenset(LEGS)
        for leg in red ^ self._red_legs:
            for handle in self.red_leg_meshes[leg]:
                handle.visible = leg in red
            for handle in self.leg_meshes[leg]:
                handle.visible = leg not in red
        self._red_legs = red

    def show_body_paths(self, commanded_xy_m: np.ndarray, planned_xy_m: np.ndarray) -> None:
        """Draw the commanded and the planned body paths, (n, 2) world ground positions each."""
        self.commanded_path.points = polyline_segments(on_ground(commanded_xy_m))
        self.planned_path.points = polyline_segments(on_ground(planned_xy_m))

    def show_foot_paths(self, visible: bool) -> None:
        """The plan's foot paths and keyframe dots: shown for a plan, hidden while driving."""
        if self.paths.visible != visible:
            self.paths.visible = visible
            self.keyframes.visible = visible

    def follow_with_grid(self, body_world_m: np.ndarray) -> None:
        """Keep the grid under a robot that drives off it: moved in whole sections, so its
        lines stay where they are on the ground."""
        offset = np.round(np.asarray(body_world_m, dtype=float)[:2] / GRID_SECTION_M)
        position = GRID_POSITION_M + np.append(offset * GRID_SECTION_M, 0.0)
        send_positions([self.grid], position[None])

    @property
    def red_legs(self) -> frozenset[str]:
        """The legs drawn in red."""
        return self._red_legs

    def set_pose(self, pose: ScenePose, treadmill: bool) -> None:
        """Move the robot: body position and heading, the 12 joint angles, contacts and the
        support line."""
        body = np.asarray(pose.body_world_m, dtype=float)
        if treadmill:
            world, base = np.array([-body[0], -body[1], 0.0]), np.array([0.0, 0.0, body[2]])
        else:
            world, base = np.zeros(3), body
        send_positions([self.world, self.base], np.stack((world, base)))
        send_orientations([self.base], yaw_quaternion(float(pose.body_yaw_rad))[None])
        cfg = np.empty(12)
        cfg[self._cfg_index] = pose.joint_angles_rad.reshape(12)
        self.urdf.update_cfg(cfg)
        if self._shown_contact is None or not np.array_equal(self._shown_contact, pose.contact):
            self._show_contacts(pose)  # stance feet stay put on the ground: redraw on change only

    def _show_contacts(self, pose: ScenePose) -> None:
        self._shown_contact = pose.contact.copy()
        for handle, foot, down in zip(self.contacts, pose.feet_world_m, pose.contact, strict=True):
            handle.visible = bool(down)
            if down:
                handle.position = foot
        stance = pose.feet_world_m[pose.contact]  # LF, RF, RH, LH go round the body in order
        if len(stance) >= 2:
            ring = np.roll(stance, -1, axis=0)
            segments = np.stack((stance, ring), axis=1)
            self.support.points = (segments if len(stance) > 2 else segments[:1]).astype(np.float32)
            self.support.visible = True
        else:
            self.support.visible = False
