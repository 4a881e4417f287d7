"""Perturbed worlds in the physics check: the default changes nothing, bit for bit; each
perturbation does what its name says in the compiled MuJoCo model or in the run."""

from __future__ import annotations

import hashlib
import math

import mujoco
import numpy as np
import pytest
from pydantic import ValidationError

from app.model.robot import default_robot
from app.physics import SimulationSettings, build_model, mjcf_from_robot, simulate
from app.physics.model import ContactSettings, robot_mass_kg
from app.planning.gait import GaitParams, plan

ROBOT = default_robot()
# Taken with the code before perturbations existed, for the built-in robot's URDF below, and
# run bit for bit the same on each MuJoCo here. The tests fail, never skip, on another URDF or
# MuJoCo: pyproject.toml pins MuJoCo; a renewed pin that moves the numbers is for a person to
# judge (docs/developing.md, "Pinned versions").
GOLDEN_URDF_SHA256 = "8fbb67b61591f672742d142784120572e1689e48b57e4d5327ecb610734a4746"
GOLDEN_MJCF_SHA256 = "274e4092f1800cb8fd3df902765fdaec22a0b3d5fe8bd20d24fd2c87d17d5f08"
GOLDEN_MUJOCO = ("4.1.0", "4.2.0")
GOLDEN_RUN = {  # the paper's gait, 2 cycles, default settings
    "mean_forward_speed_mps": 0.032167041979811455,
    "lateral_drift_m": 0.015144020144105366,
    "roll_rms_rad": 0.11654848297293931,
    "peak_torque_max_nm": 1.0119991602916318,
}
GOLDEN_SERIES_SHA256 = "74aa8bda18e6d39ee81013c6ae4108cedfd50a6f187c5988ec77aff3fa9d014e"


def _same_urdf() -> None:
    digest = hashlib.sha256(ROBOT.urdf_path.read_bytes()).hexdigest()
    assert digest == GOLDEN_URDF_SHA256, (
        "the built-in URDF changed since the goldens were taken: take them anew with the code "
        "before perturbations (git history of this file) on the new URDF"
    )


def test_the_default_world_writes_the_same_mjcf_as_before_perturbations():
    _same_urdf()
    text = mjcf_from_robot(ROBOT)
    assert hashlib.sha256(text.encode()).hexdigest() == GOLDEN_MJCF_SHA256
    nominal = SimulationSettings()
    assert mjcf_from_robot(ROBOT, mass=nominal.mass_distribution) == text
    assert nominal.world_servo(ROBOT.servo) is ROBOT.servo


def test_the_default_world_runs_bit_for_bit_as_before_perturbations():
    _same_urdf()
    result = simulate(plan(GaitParams()), SimulationSettings(cycles=2))
    where = f"MuJoCo {mujoco.__version__} (the goldens hold on {', '.join(GOLDEN_MUJOCO)})"
    for name, value in GOLDEN_RUN.items():
        assert getattr(result.metrics, name) == value, f"{name} on {where}"
    series = result.record.body_pos_m.tobytes() + result.record.joint_torque_nm.tobytes()
    assert hashlib.sha256(series).hexdigest() == GOLDEN_SERIES_SHA256, f"the series on {where}"


def _compiled(settings: SimulationSettings):
    robot = ROBOT
    servo = settings.world_servo(robot.servo)
    if servo is not robot.servo:
        import dataclasses

        robot = dataclasses.replace(robot, servo=servo)
    return build_model(robot, ContactSettings(settings.friction), mass=settings.mass_distribution)


def _robot_com(qm) -> np.ndarray:
    data = mujoco.MjData(qm.model)
    mujoco.mj_forward(qm.model, data)
    return data.subtree_com[qm.base_body] - data.xpos[qm.base_body]


def test_mass_scale_and_payload_change_the_robots_mass():
    nominal = _compiled(SimulationSettings())
    heavy = _compiled(SimulationSettings(mass_scale=1.2, payload_kg=0.25))
    total = robot_mass_kg(ROBOT)
    assert nominal.model.body_mass.sum() == pytest.approx(total)
    assert heavy.model.body_mass.sum() == pytest.approx(1.2 * total + 0.25)
    # A leg link is only scaled; the payload rides on the base.
    leg = nominal.model.body("LF_thigh").id
    assert heavy.model.body_mass[leg] == pytest.approx(1.2 * nominal.model.body_mass[leg])
    # Carried by the body, the payload lifts the robot's centre of mass but does not move it
    # sideways.
    heavy_com, nominal_com = _robot_com(heavy), _robot_com(nominal)
    assert np.allclose(heavy_com[:2], nominal_com[:2], atol=1e-9)
    assert heavy_com[2] > nominal_com[2]


@pytest.mark.parametrize("offset", [(0.01, 0.0, 0.0), (-0.004, 0.007, 0.0)])
def test_the_centre_of_mass_moves_by_the_offset(offset):
    for masses in ({}, {"mass_scale": 0.8, "payload_kg": 0.2}):
        before = _robot_com(_compiled(SimulationSettings(**masses)))
        moved = _robot_com(_compiled(SimulationSettings(com_offset_m=offset, **masses)))
        assert np.allclose(moved - before, offset, atol=1e-9)


def test_a_weaker_and_slower_servo_scales_torque_gain_and_back_emf():
    nominal = _compiled(SimulationSettings())
    weak = _compiled(SimulationSettings(stall_torque_scale=0.7, servo_speed_scale=0.8))
    assert weak.model.actuator_forcerange[0, 1] == pytest.approx(
        0.7 * nominal.model.actuator_forcerange[0, 1]
    )
    assert weak.model.actuator_gainprm[0, 0] == pytest.approx(
        0.7 * nominal.model.actuator_gainprm[0, 0]
    )
    # Back-EMF damping: stall torque over top speed.
    assert weak.model.dof_damping[-1] == pytest.approx(0.7 / 0.8 * nominal.model.dof_damping[-1])
    result = simulate(plan(GaitParams()), SimulationSettings(cycles=1, stall_torque_scale=0.7))
    assert result.metrics.stall_torque_nm == pytest.approx(0.7 * ROBOT.servo.stall_torque_nm)


def test_command_latency_delays_every_servo_command():
    gait = plan(GaitParams())
    on_time = simulate(gait, SimulationSettings(cycles=1))
    late = simulate(gait, SimulationSettings(cycles=1, command_latency_s=0.02))
    frame = 4  # 20 ms servo frames of 5 ms samples: one frame late
    # (exactly, but for the last bits of k·T/N - 20 ms against (k - 4)·T/N)
    assert np.allclose(
        late.record.commanded_rad[2 * frame :],
        on_time.record.commanded_rad[frame:-frame],
        rtol=0,
        atol=1e-12,
    )
    assert np.array_equal(late.record.commanded_rad[:frame], on_time.record.commanded_rad[:frame])
    assert late.metrics.mean_forward_speed_mps != on_time.metrics.mean_forward_speed_mps


def test_friction_reaches_the_feet():
    slippery = _compiled(SimulationSettings(friction=0.5))
    foot = slippery.foot_geoms[0]
    assert slippery.model.geom_friction[foot, 0] == pytest.approx(0.5)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("mass_scale", 0.0),
        ("mass_scale", math.nan),
        ("payload_kg", -0.1),
        ("com_offset_m", (0.06, 0.0, 0.0)),
        ("stall_torque_scale", 0.0),
        ("servo_speed_scale", math.inf),
        ("command_latency_s", -0.01),
    ],
)
def test_perturbations_are_validated(field, value):
    with pytest.raises(ValidationError) as caught:
        SimulationSettings(**{field: value})
    assert caught.value.errors()[0]["loc"][0] == field
