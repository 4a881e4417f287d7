"""Run a planned trot in MuJoCo: settle in the first keyframe's pose, then play the keyframes.

The control loop is the servo controller of section 5 of the paper: every servo pulse frame
(20 ms for hobby servos) the actuator targets become the controller's current command
(``app.physics.playback``). Between frames MuJoCo integrates at ``timestep_s`` and the run is
sampled every ``sample_interval_s``. Nothing is random, so the same plan and settings give the
same numbers.

The world can be perturbed through the settings (``app.physics.settings``): the model is built
with their masses and servo, and with ``command_latency_s`` the servos get at each frame the
command the controller sent that long before (the first keyframe's until then).

``simulate`` blocks, reports progress and can be cancelled between samples; the designer runs it
in a child process through ``app.physics.job.start_simulation``.
"""

from __future__ import annotations

import dataclasses
import multiprocessing.synchronize
import threading
import time
from collections.abc import Callable

import mujoco
import numpy as np

from app.core.errors import TrotterError, UserError
from app.physics.metrics import RunRecord, compute_metrics, quat_multiply, roll_pitch_yaw
from app.physics.metrics import yaw_quaternion as _yaw_quaternion
from app.physics.model import ContactSettings, QuadrupedModel, build_model
from app.physics.mujoco_log import route_warnings
from app.physics.playback import commanded_angles
from app.physics.result import PhysicsResult
from app.physics.settings import SimulationSettings
from app.planning.gait import GaitParams, GaitPlan

ProgressCallback = Callable[[float], None]
# Height above the ground the lowest foot starts at before settling (m).
_DROP_CLEARANCE_M = 0.001
# Samples between two progress reports / cancel checks.
_REPORT_EVERY_SAMPLES = 20


class SimulationCancelledError(TrotterError):
    """The run was cancelled through its cancel event."""


class InfeasiblePlanError(UserError, ValueError):
    """The plan has problems (unreachable targets, limits, speed): there is nothing to run."""


class PhysicsUnstableError(TrotterError, RuntimeError):
    """MuJoCo's integration blew up (it then resets the state): the numbers would be garbage."""


_UNSTABLE_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQPOS,
)


def _check_stable(data: mujoco.MjData, settle_s: float) -> None:
    if any(data.warning[int(w)].number for w in _UNSTABLE_WARNINGS):
        raise PhysicsUnstableError(
            f"the simulation became unstable near t = {data.time - settle_s:.2f} s: the servo "
            "settings are too stiff or too lightly damped for the time step"
        )


def _planned_support(params: GaitParams, times_s: np.ndarray) -> np.ndarray:
    """(times, 4) whether the plan has each foot on the ground (section 4: phase < β)."""
    phase = np.mod(times_s[:, None] / params.period_s + np.asarray(params.phase_offsets), 1.0)
    return phase < params.duty


def _initial_pose(qm: QuadrupedModel, data: mujoco.MjData, angles: np.ndarray) -> None:
    """Stand the robot in ``angles`` (12,) with its lowest foot just above the ground."""
    model = qm.model
    mujoco.mj_resetData(model, data)
    data.qpos[qm.joint_qpos_index] = angles
    # The body frame level and facing +x: the URDF's root wherever that puts it.
    if qm.root_in_body is not None:
        data.qpos[:3] = qm.root_in_body[:3, 3]
    data.qpos[3:7] = qm.root_quat_wxyz()
    mujoco.mj_kinematics(model, data)
    lowest = (data.geom_xpos[qm.foot_geoms, 2] - qm.foot_radius_m).min()
    data.qpos[2] += -lowest + _DROP_CLEARANCE_M
    data.ctrl[qm.actuator_index] = angles
    mujoco.mj_forward(model, data)


def simulate(
    plan: GaitPlan,
    settings: SimulationSettings | None = None,
    *,
    progress: ProgressCallback | None = None,
    cancel: threading.Event | multiprocessing.synchronize.Event | None = None,
    quadruped: QuadrupedModel | None = None,
) -> PhysicsResult:
    """Run ``plan`` for ``settings.cycles`` cycles and measure it (see ``app.physics.metrics``).

    ``progress(fraction)`` is called from the running thread now and then with 0..1;
    setting ``cancel`` stops the run with ``SimulationCancelledError``. Raises
    ``InfeasiblePlanError`` for a plan with problems.
    """
    route_warnings()  # not into MUJOCO_LOG.TXT in the working folder
    settings = settings or SimulationSettings()
    if not plan.feasible:
        raise InfeasiblePlanError(f"infeasible gait: {plan.problems[0].message}")
    robot = plan.robot
    servo = settings.world_servo(robot.servo)
    world_robot = robot if servo is robot.servo else dataclasses.replace(robot, servo=servo)
    if quadruped is None:
        contact = ContactSettings(friction=settings.friction)
        quadruped = build_model(
            world_robot, contact, settings.timestep_s, settings.mass_distribution
        )
    qm = quadruped
    model = qm.model
    data = mujoco.MjData(model)
    started = time.perf_counter()

    params = plan.params
    steps_per_sample = settings.steps_per_sample
    per_update = settings.samples_per_update
    dt_sample = settings.sample_interval_s
    samples = round(settings.cycles * params.period_s / dt_sample) + 1
    total_steps = settings.settle_steps + (samples - 1) * steps_per_sample

    # Command at each servo frame, in actuator order.
    update_times = np.arange(0, samples, per_update) * dt_sample
    if settings.command_latency_s > 0:
        update_times = update_times - settings.command_latency_s  # clamped to t = 0 below
    commands = commanded_angles(plan, update_times, settings.interpolation).reshape(-1, 12)
    order = np.argsort(qm.actuator_index)
    commands = np.ascontiguousarray(commands[:, order])

    _initial_pose(qm, data, plan.joint_angles_rad[0].reshape(12))

    def report(done_steps: int) -> None:
        _check_stable(data, settings.settle_s)
        if cancel is not None and cancel.is_set():
            raise SimulationCancelledError("simulation cancelled")
        if progress is not None:
            progress(min(1.0, done_steps / total_steps))

    report(0)
    settle_chunk = steps_per_sample * _REPORT_EVERY_SAMPLES
    settled = 0
    while settled < settings.settle_steps:
        chunk = min(settle_chunk, settings.settle_steps - settled)
        mujoco.mj_step(model, data, nstep=chunk)
        settled += chunk
        report(settled)

    # Whole MuJoCo arrays are copied per sample (cheap); indexing waits until the run is over.
    qpos = np.empty((samples, model.nq))
    qvel = np.empty((samples, model.nv))
    drive = np.empty((samples, model.nu))
    ctrl = np.empty((samples, model.nu))
    site_xpos = np.empty((samples, model.nsite, 3))
    geom_xpos = np.empty((samples, model.ngeom, 3))
    geom_xmat = np.empty((samples, model.ngeom, 9))
    body_contact = np.zeros(samples, dtype=bool)
    leg_contact = np.zeros(samples, dtype=bool)
    body_geom = qm.body_geom_mask
    leg_geom = ~body_geom
    leg_geom[qm.foot_geoms] = False
    leg_geom[qm.ground_geom] = False

    def record(k: int) -> None:
        qpos[k] = data.qpos
        qvel[k] = data.qvel
        drive[k] = data.actuator_force
        ctrl[k] = data.ctrl
        site_xpos[k] = data.site_xpos
        geom_xpos[k] = data.geom_xpos
        geom_xmat[k] = data.geom_xmat
        if data.ncon:
            touching = data.contact.geom[: data.ncon]
            body_contact[k] = body_geom[touching].any()
            leg_contact[k] = leg_geom[touching].any()

    # mj_step1 brings kinematics and contacts up to the current state before each sample;
    # mj_step2 then finishes that step with the (possibly new) servo command.
    mujoco.mj_step1(model, data)
    record(0)
    for k in range(1, samples):
        if (k - 1) % per_update == 0:
            data.ctrl[:] = commands[(k - 1) // per_update]
        mujoco.mj_step2(model, data)
        if steps_per_sample > 1:
            mujoco.mj_step(model, data, nstep=steps_per_sample - 1)
        mujoco.mj_step1(model, data)
        record(k)
        if k % _REPORT_EVERY_SAMPLES == 0:
            report(settled + k * steps_per_sample)
    wall_s = time.perf_counter() - started
    _check_stable(data, settings.settle_s)
    if progress is not None:
        progress(1.0)

    # Into the gait's world frame: origin under the body at the start, x along its heading.
    body_position, body_orientation = qm.body_pose(qpos)
    start_yaw = float(roll_pitch_yaw(body_orientation[0])[2])
    cos_yaw, sin_yaw = np.cos(start_yaw), np.sin(start_yaw)
    to_start = np.array([[cos_yaw, sin_yaw, 0.0], [-sin_yaw, cos_yaw, 0.0], [0.0, 0.0, 1.0]])
    origin = np.array([body_position[0, 0], body_position[0, 1], 0.0])

    def into_start(points: np.ndarray) -> np.ndarray:
        return (points - origin) @ to_start.T

    body_quat = quat_multiply(_yaw_quaternion(-start_yaw), body_orientation)
    damping = servo.effective_damping_nm_s_per_rad
    drive_torque = drive[:, qm.actuator_index].reshape(samples, 4, 3)
    joint_speed = qvel[:, qm.joint_dof_index].reshape(samples, 4, 3)
    centres = geom_xpos[:, qm.foot_geoms]
    # Only robot-ground pairs collide, so a foot touches when its sphere dips below the plane;
    # the body's and the legs' other contacts are read from MuJoCo's list as they happen.
    foot_contact = centres[..., 2] - qm.foot_radius_m < 0.0
    feet = into_start(site_xpos[:, qm.foot_sites])
    if robot.sphere_feet:
        feet[..., 2] -= robot.foot_radius_m  # a sphere's lowest point, as the plan's feet
    rotations = geom_xmat[:, qm.foot_geoms].reshape(samples, 4, 3, 3)
    record_data = RunRecord(
        times_s=np.arange(samples) * dt_sample,
        body_pos_m=into_start(body_position),
        body_quat_wxyz=body_quat,
        joint_angles_rad=qpos[:, qm.joint_qpos_index].reshape(samples, 4, 3),
        commanded_rad=ctrl[:, qm.actuator_index].reshape(samples, 4, 3),
        joint_torque_nm=drive_torque - damping * joint_speed,
        drive_torque_nm=drive_torque,
        feet_m=feet,
        foot_centres_m=into_start(centres),
        foot_rotations=to_start[None, None] @ rotations,
        foot_radius_m=qm.foot_radius_m,
        foot_contact=foot_contact,
        planned_support=_planned_support(params, np.arange(samples) * dt_sample),
        body_contact=body_contact,
        leg_contact=leg_contact,
    )
    metrics = compute_metrics(
        record_data,
        planned_speed_mps=params.body_speed_mps,
        planned_lateral_speed_mps=params.lateral_speed_mps,
        planned_yaw_rate_rad_s=params.yaw_rate_rad_s,
        planned_body_height_m=params.body_height_m,
        period_s=params.period_s,
        cycles=settings.cycles,
        stall_torque_nm=servo.stall_torque_nm,
        fall_tilt_rad=settings.fall_tilt_rad,
    )
    return PhysicsResult(
        params=params,
        settings=settings,
        robot_name=robot.name,
        servo=robot.servo,
        record=record_data,
        metrics=metrics,
        wall_time_s=wall_s,
        physics_steps=total_steps,
    )
