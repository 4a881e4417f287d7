"""Is the servo strong enough? The stand pose's holding torques (app.servo.strength) against
lever arms worked out by hand, the warning and suggestion at import, servo files of the user's
own (and bad ones refused in one line), and the library's datasheet figures."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from app.core.paths import user_robots_dir
from app.model.kinematics import leg_chain_points
from app.model.robot import JOINTS, LEGS, Robot, load_robot
from app.model.servo_library import (
    KGF_CM_TO_NM,
    ServoLibraryError,
    load_servo_file,
    resolve_servo,
    servo_library,
)
from app.robot_import import import_urdf
from app.servo.strength import (
    GRAVITY_M_S2,
    WARN_FRACTION,
    check_servo,
    stand_load,
    weakest_servo_that_holds,
)
from tests.support.urdf_samples import Sample
from tests.unit.cli.test_plan import assert_one_line_user_error, run_main

A1_MASSES_KG = {"trunk": 4.714, "hip": 0.696, "thigh": 1.013, "shank": 0.166}  # 12.2 kg


def a1(total_kg: float = 12.214, **changes) -> Sample:
    """A Unitree A1-like sample: its hip spacing, 8.4 cm hip offset, 20 cm thigh and calf."""
    k = total_kg / 12.214
    masses = changes.pop("mass_kg", {part: k * kg for part, kg in A1_MASSES_KG.items()})
    changes.setdefault("robot", "a1")
    return Sample(
        style="unitree",
        b_m=0.1805,
        w_m=0.047,
        l1_m=0.0838,
        l2_m=0.2,
        l3_m=0.2,
        mass_kg=masses,
        **changes,
    )


def imported_robot(tmp_path: Path, sample: Sample, **kwargs) -> Robot:
    tmp_path.mkdir(parents=True, exist_ok=True)
    path = tmp_path / f"{sample.robot}.urdf"
    path.write_text(sample.urdf())
    return load_robot(import_urdf(path, **kwargs).save())


# --- the torques against lever arms --------------------------------------------------------------


@pytest.mark.parametrize(
    "changes",
    [{}, {"flip_right_axes": True}, {"base_forward": "-x"}, {"knee_limits_rad": (0.8, 2.7)}],
    ids=["plain", "flipped right axes", "facing -x", "knees bending forward"],
)
def test_stand_torques_are_the_lever_arms_of_the_foot_and_the_legs(
    tmp_path: Path, changes: dict
) -> None:
    """Each link's centre of mass is mid-link (hip: on the roll axis); the foot sphere is
    tiny, so the foot is the shank's end. By hand: the ground's push F at the foot P and each
    link's weight m·g at its centre, about the joint's axis (y for the pitch joints, x for the
    roll, the hips standing at zero roll)."""
    masses = {"trunk": 3.0, "hip": 0.3, "thigh": 0.4, "shank": 0.25}
    sample = a1(mass_kg=masses, foot_radius_m=1e-7, **changes)
    robot = imported_robot(tmp_path, sample)
    load = stand_load(robot)
    q = load.angles_rad
    np.testing.assert_allclose(q[:, 0], 0.0, atol=1e-9)
    hip, shoulder, knee, foot = np.moveaxis(leg_chain_points(q, robot), -2, 0)
    total = masses["trunk"] + 4 * (masses["hip"] + masses["thigh"] + masses["shank"])
    assert load.mass_kg == pytest.approx(total)
    g = GRAVITY_M_S2
    thigh_com, shank_com = (shoulder + knee) / 2, (knee + foot) / 2
    com = (
        masses["hip"] * hip.sum(0)
        + masses["thigh"] * thigh_com.sum(0)
        + masses["shank"] * shank_com.sum(0)
    ) / total  # the trunk's centre of mass is at the base origin
    # Four vertical pushes carrying the weight with no moment about the centre of mass; with
    # a rectangle of feet the least-norm split is the same on the left and on the right.
    ahead = foot[:, 0] - com[0]
    front = ahead > 0
    force = np.empty(4)
    force[front] = total * g / 2 * -ahead[~front][0] / (ahead[front][0] - ahead[~front][0])
    force[~front] = total * g / 2 - force[front]
    np.testing.assert_allclose(load.foot_force_n, force, rtol=1e-6)
    m_t, m_s = masses["thigh"] * g, masses["shank"] * g
    knee_nm = np.abs((foot[:, 0] - knee[:, 0]) * force - (shank_com[:, 0] - knee[:, 0]) * m_s)
    shoulder_nm = np.abs(
        (foot[:, 0] - shoulder[:, 0]) * force
        - (thigh_com[:, 0] - shoulder[:, 0]) * m_t
        - (shank_com[:, 0] - shoulder[:, 0]) * m_s
    )
    roll_nm = np.abs(
        (foot[:, 1] - hip[:, 1]) * force
        - (thigh_com[:, 1] - hip[:, 1]) * m_t
        - (shank_com[:, 1] - hip[:, 1]) * m_s
    )
    np.testing.assert_allclose(load.torque_nm[:, 2], knee_nm, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(load.torque_nm[:, 1], shoulder_nm, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(load.torque_nm[:, 0], roll_nm, rtol=1e-5, atol=1e-7)
    assert knee_nm.min() > 0.3  # the knees carry the robot through a real lever arm


def test_the_torques_scale_with_the_mass(tmp_path: Path) -> None:
    light = stand_load(imported_robot(tmp_path / "a", a1(3.0, robot="light")))
    heavy = stand_load(imported_robot(tmp_path / "b", a1(12.0, robot="heavy")))
    np.testing.assert_allclose(heavy.torque_nm, 4.0 * light.torque_nm, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(heavy.angles_rad, light.angles_rad, atol=1e-12)


# --- the warning and the suggestion --------------------------------------------------------------


def test_a_12_kg_a1_with_the_default_servo_warns_that_none_will_do(capsys, tmp_path: Path):
    path = tmp_path / "a1.urdf"
    path.write_text(a1().urdf())
    code, out, err = run_main(capsys, "robot", "import", str(path))
    assert code == 0, err
    check = check_servo(load_robot(user_robots_dir() / "a1"))
    assert check.stall_torque_nm == pytest.approx(2.108)
    assert check.load.mass_kg == pytest.approx(12.214)
    worst = check.load.worst_nm
    assert worst > check.stall_torque_nm  # the knees cannot even hold it
    strongest = max(servo_library().values(), key=lambda m: m.stall_torque_nm)
    assert worst > WARN_FRACTION * strongest.stall_torque_nm
    assert check.suggestion is None
    knee = next(line for line in out.splitlines() if line.strip().startswith("knee:"))
    share = round(100 * check.load.by_joint()["knee"][1] / 2.108)
    assert f"({share} % of stall" in knee and "<- past 50 %" in knee
    warning = next(line for line in out.splitlines() if "warning: the servos" in line)
    assert f"no servo of the library does (it needs {2 * worst:.3g} N·m stall" in warning
    assert f"the strongest, the {strongest.key}" in warning


def test_a_lighter_a1_with_a_weak_servo_is_told_which_would_do(capsys, tmp_path: Path):
    path = tmp_path / "a1.urdf"
    path.write_text(a1(3.0).urdf())
    code, out, err = run_main(capsys, "robot", "import", str(path), "--servo", "MG996R")
    assert code == 0, err
    check = check_servo(load_robot(user_robots_dir() / "a1"))
    worst = check.load.worst_nm
    assert worst > WARN_FRACTION * 1.079
    suggested = check.suggestion
    assert suggested is not None
    assert worst <= WARN_FRACTION * suggested.stall_torque_nm
    weaker = [m for m in servo_library().values() if m.stall_torque_nm < suggested.stall_torque_nm]
    assert weaker and all(worst > WARN_FRACTION * m.stall_torque_nm for m in weaker)
    assert f"(--servo {suggested.key})" in out
    # With the suggested servo the import has nothing to warn about.
    code, out, err = run_main(
        capsys, "robot", "import", str(path), "--servo", suggested.key, "--overwrite"
    )
    assert code == 0, err
    assert "warning: the servos" not in out and "<- past 50 %" not in out
    assert check_servo(load_robot(user_robots_dir() / "a1")).ok


def test_the_weakest_servo_that_holds() -> None:
    ranked = sorted(servo_library().values(), key=lambda m: m.stall_torque_nm)
    for weaker, model in itertools.pairwise(ranked):
        just_over = WARN_FRACTION * weaker.stall_torque_nm * 1.001
        assert weakest_servo_that_holds(just_over) is model
    assert weakest_servo_that_holds(0.0) is ranked[0]
    assert weakest_servo_that_holds(WARN_FRACTION * ranked[-1].stall_torque_nm * 1.01) is None


def test_robot_new_and_show_print_the_check(capsys) -> None:
    dims = ["--b", "0.085", "--w", "0.07", "--h", "0.02", "--l1", "0.02", "--l2", "0.075"]
    code, out, err = run_main(capsys, "robot", "new", "mini", *dims, "--l3", "0.075")
    assert code == 0, err
    assert "mass: 1.360 kg" in out
    assert "servo check (standing, 1.36 kg on four feet" in out
    assert "knee:" in out and "warning" not in out
    code, out, err = run_main(capsys, "robot", "new", "tiny", *dims, "--l3", "0.075",
                              "--servo", "SG90", "--mass", "2.0")  # fmt: skip
    assert code == 0, err
    assert "<- past 50 %" in out and "warning: the servos hold the stand pose" in out
    code, out, _ = run_main(capsys, "robot", "show", "tiny")
    assert code == 0 and "warning: the servos hold the stand pose" in out
    code, out, _ = run_main(capsys, "robot", "show", "tiny", "--format", "json")
    check = json.loads(out)["servo_check"]
    assert check["ok"] is False and check["suggestion"] is not None
    assert set(check["torque_nm"]) == {f"{leg}_{j}" for leg in LEGS for j in JOINTS}
    assert sum(check["foot_force_n"]) == pytest.approx(2.0 * GRAVITY_M_S2, rel=1e-6)


# --- servo files ---------------------------------------------------------------------------------

BIG_SERVO = {
    "name": "Hobby 100 kg·cm steel-gear servo at 8.4 V",
    "voltage_v": 8.4,
    "seconds_per_60deg": 0.18,
    "stall_torque_kgf_cm": 100.0,
    "travel_deg": 180,
    "mass_g": 170,
    "pulse_min_us": 500,
    "pulse_max_us": 2500,
}


def test_a_servo_file_of_the_users_own(capsys, tmp_path: Path) -> None:
    servo_file = tmp_path / "big_servo.json"
    servo_file.write_text(json.dumps(BIG_SERVO))
    model = load_servo_file(servo_file)
    assert model.key == "big_servo" and model.protocol == "pwm"
    assert model.stall_torque_nm == pytest.approx(100 * KGF_CM_TO_NM)
    assert set(model.estimated) == {"size_mm", "full_torque_error_deg", "armature_kg_m2"}
    assert resolve_servo(str(servo_file)) == model
    path = tmp_path / "a1.urdf"
    path.write_text(a1().urdf())
    code, out, err = run_main(capsys, "robot", "import", str(path), "--servo", str(servo_file))
    assert code == 0, err
    robot_json = json.loads((user_robots_dir() / "a1" / "robot.json").read_text())
    assert robot_json["servo"]["name"] == BIG_SERVO["name"]
    assert robot_json["servo"]["stall_torque_nm"] == pytest.approx(9.80665)
    assert "big_servo.json: your own figures" in robot_json["servo"]["source"]
    assert "servo big_servo" in out and "9.81 N·m stall" in out and "warning: the servos" not in out
    robot = load_robot(user_robots_dir() / "a1")
    np.testing.assert_allclose(robot.joint_upper_rad[:, 0], 0.8)  # within its 180° travel
    # robot new: the servo's mass goes into the model.
    dims = ["--b", "0.2", "--w", "0.1", "--h", "0.02", "--l1", "0.05", "--l2", "0.2", "--l3", "0.2"]
    code, out, err = run_main(capsys, "robot", "new", "big", *dims, "--servo", str(servo_file))
    assert code == 0, err
    assert f"mass: {0.40 + 4 * 0.170 + 4 * (0.185 + 0.190 + 0.025):.3f} kg" in out


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        ("{not json", "not valid JSON (line 1"),
        (json.dumps([1, 2]), "a servo must be a JSON object"),
        (json.dumps({k: v for k, v in BIG_SERVO.items() if k != "name"}), "missing field 'name'"),
        (
            json.dumps({k: v for k, v in BIG_SERVO.items() if k != "stall_torque_kgf_cm"}),
            "missing field 'stall_torque_kgf_cm' (or stall_torque_nm)",
        ),
        (json.dumps({**BIG_SERVO, "stall_torque": 3}), "unknown field 'stall_torque'"),
        (json.dumps({**BIG_SERVO, "travel_deg": -90}), "travel_deg must be positive"),
        (json.dumps({**BIG_SERVO, "travel_deg": 720}), "more than a full turn"),
        (json.dumps({**BIG_SERVO, "mass_g": "heavy"}), "mass_g must be a number"),
        (json.dumps({**BIG_SERVO, "pulse_min_us": 2500, "pulse_max_us": 500}), "pulse range"),
        (json.dumps({**BIG_SERVO, "stall_torque_nm": 2.0}), "is not stall_torque_kgf_cm"),
        (json.dumps({**BIG_SERVO, "protocol": "can"}), "protocol must be pwm or lx16a"),
        (
            json.dumps({**BIG_SERVO, "seconds_per_60deg": math.inf}).replace("Infinity", "1e999"),
            "seconds_per_60deg must be a number",
        ),
        (None, "cannot read it"),
    ],
)
def test_bad_servo_files_are_refused_in_one_line(capsys, tmp_path, content, needle) -> None:
    servo_file = tmp_path / "mine.json"
    if content is not None:
        servo_file.write_text(content)
    with pytest.raises(ServoLibraryError, match=r"^servo file mine\.json: "):
        load_servo_file(servo_file)
    path = tmp_path / "a1.urdf"
    path.write_text(a1(3.0).urdf())
    code, _, err = run_main(capsys, "robot", "import", str(path), "--servo", str(servo_file))
    assert_one_line_user_error(code, err, "--servo: servo file mine.json: ", needle)
    dims = ["--b", "0.2", "--w", "0.1", "--h", "0.02", "--l1", "0.05", "--l2", "0.2", "--l3", "0.2"]
    code, _, err = run_main(capsys, "robot", "new", "big", *dims, "--servo", str(servo_file))
    assert_one_line_user_error(code, err, needle)
    assert not user_robots_dir().exists() or not list(user_robots_dir().iterdir())


# --- the library ---------------------------------------------------------------------------------


def test_the_library_has_the_hobby_quadrupeds_servos_each_figure_cited() -> None:
    library = servo_library()
    assert {"MG90S", "MG92B", "ES08MA-II", "DS3225", "LX-16A"} <= set(library)
    assert resolve_servo("es08ma ii") is library["ES08MA-II"]
    for key, model in library.items():
        cited = model.source
        assert f"{model.seconds_per_60deg:g} s/60°" in cited, key
        assert f"{model.stall_torque_kgf_cm:g} kgf·cm" in cited, key
        assert f"{model.mass_g:g} g" in cited, key
        if "travel_deg" not in model.estimated:
            assert f"{model.travel_deg:g}°" in model.name + cited, key
        assert f"{model.voltage_v:g} V" in cited + model.name, key
    strengths = [library[k].stall_torque_nm for k in ("SG90", "MG90S", "MG92B", "DS3218MG")]
    assert strengths == sorted(strengths)
    assert library["DS3225"].stall_torque_nm > library["DS3218MG"].stall_torque_nm


def test_the_api_import_reports_the_check_and_warns(client) -> None:
    """``POST /api/robots/import`` answers with the same check, and its warning among the
    import's warnings, as ``trotter robot import`` prints them."""
    reply = client.post("/api/robots/import", json={"urdf": a1().urdf(), "name": "a1_api"})
    assert reply.status_code == 201, reply.text
    report = reply.json()
    check = check_servo(load_robot(user_robots_dir() / "a1_api"))
    assert report["servo_check"] == json.loads(json.dumps(check.to_dict()))
    assert report["servo_check"]["ok"] is False
    assert f"servo check: {check.warning()}" in report["warnings"]
