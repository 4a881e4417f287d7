"""Imported robots load as Trotter robots: the importer's folders (app.robot_import) read by
app.model.robot give the same joint map, base frame and feet as the import found, the FK equals
yourdfpy's, a sensible trot plans feasibly, and the physics check runs it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.model.kinematics import forward_kinematics, inverse_kinematics
from app.model.robot import LEGS, Robot, load_robot, load_urdf
from app.physics import SimulationSettings, simulate
from app.planning.gait import plan
from app.robot_import import import_urdf
from tests.support.urdf_factory import yourdfpy_feet
from tests.support.urdf_samples import Sample
from tests.unit.planning.test_gait_general import sensible_gait

SAMPLES = {
    "unitree": Sample(style="unitree"),
    "spotmicro": Sample(style="spotmicro"),
    "anymal": Sample(style="anymal"),
    "numbered": Sample(style="numbered"),
    "facing -x": Sample(style="anymal", base_forward="-x"),
    "facing +y": Sample(style="unitree", base_forward="+y"),
    "flipped right axes": Sample(flip_right_axes=True),
    "knees bent at zero": Sample(style="spotmicro", knee_bend_rad=0.6),
    "placeholder inertias": Sample(inertia="placeholder"),
}


def _import(tmp_path: Path, sample: Sample):
    source = tmp_path / "src" / f"{sample.robot}.urdf"
    source.parent.mkdir(parents=True)
    source.write_text(sample.urdf())
    result = import_urdf(source)
    return result, load_robot(result.save())


@pytest.mark.parametrize("sample", SAMPLES.values(), ids=SAMPLES.keys())
def test_an_imported_robot_loads_with_what_the_import_found(tmp_path, sample):
    result, robot = _import(tmp_path, sample)
    assert robot.joint_map == result.joint_map
    assert robot.base_link == result.base_link
    np.testing.assert_allclose(robot.base_rotation, result.base_rotation, atol=1e-12)
    zero = forward_kinematics(np.zeros((4, 3)), robot)
    for i, leg in enumerate(LEGS):
        np.testing.assert_allclose(zero[i], result.legs[leg].foot_body_m, atol=1e-9)
        np.testing.assert_allclose(zero[i], sample.foot_body_m(leg), atol=1e-9)
    urdf = load_urdf(robot.urdf_path)
    angles = np.random.default_rng(1).uniform(-np.pi, np.pi, size=(40, 4, 3))
    np.testing.assert_allclose(
        forward_kinematics(angles, robot), yourdfpy_feet(urdf, robot, angles), atol=1e-9
    )


def _stands(robot: Robot) -> bool:
    stance = robot.stance_anchor_m.copy()
    stance[:, 2] = -robot.default_body_height_m
    return bool(inverse_kinematics(stance, robot).ok.all())


@pytest.mark.parametrize("sample", SAMPLES.values(), ids=SAMPLES.keys())
def test_an_imported_robot_stands_and_trots(tmp_path, sample):
    _, robot = _import(tmp_path, sample)
    assert _stands(robot)
    gait = plan(sensible_gait(robot), robot)
    assert gait.feasible, gait.problems[:2]


# The samples weigh 10.8 kg, far beyond hobby servos: the physics check gets a light one.
HOBBY_MASSES_KG = {"trunk": 0.8, "hip": 0.06, "thigh": 0.08, "shank": 0.02}


@pytest.mark.parametrize("name", ["unitree", "placeholder inertias", "facing -x"])
def test_the_physics_check_runs_an_imported_robot(tmp_path, name):
    _, robot = _import(tmp_path, SAMPLES[name].with_(mass_kg=HOBBY_MASSES_KG))
    gait = plan(sensible_gait(robot), robot)
    result = simulate(gait, SimulationSettings(cycles=1, settle_s=0.2))
    assert np.isfinite(result.record.body_pos_m).all()
    error = np.abs(result.record.joint_angles_rad - result.record.commanded_rad)
    assert error.mean() < np.radians(5.0)
