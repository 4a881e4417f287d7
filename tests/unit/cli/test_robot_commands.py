"""The robot library everywhere: ``trotter robot`` commands, ``--robot NAME`` on every subcommand,
``Session.set_robot``, per-robot calibration and presets in the user's data folder, and the
robot API routes (with the token rules off loopback)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.api import ApiSettings, create_app
from app.core.paths import user_robots_dir
from app.model.robot import DEFAULT_ROBOT_DIR, default_robot, load_robot
from app.model.robot_library import list_robots, resolve_robot
from app.planning.default_gait import robot_default_gait
from app.planning.gait import GaitParams
from app.planning.presets import list_presets, load_preset, presets_dir, save_preset
from app.robot_import.builder import build_robot
from app.runtime.session import Session, SessionChange
from app.servo.calibration import SERVO_MAP_FILE, load_servo_map, servo_map_path
from app.servo.controller import ServoController
from app.servo.streamer import StreamError
from tests.support.api_helpers import bearer
from tests.unit.cli.test_plan import assert_one_line_user_error, run_main

BUILTIN_URDF = DEFAULT_ROBOT_DIR / "little_quadruped.urdf"
MINI_GAIT = ("--stride", "0.04", "--swing-height", "0.01", "--body-height", "0.13")
MINI = ("--b", "0.06", "--w", "0.05", "--h", "0.01", "--l1", "0.02", "--l2", "0.06", "--l3", "0.06")


def _digest(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def _saved_robot(name: str, **dims: float) -> Path:
    size = {"b_m": 0.085, "w_m": 0.07, "h_m": 0.02, "l1_m": 0.02, "l2_m": 0.075, "l3_m": 0.075}
    return build_robot(name, **{**size, **dims}).save()


# --- CLI ---------------------------------------------------------------------------------------


def test_robot_new_then_plan_for_it_by_name(capsys):
    code, out, err = run_main(capsys, "robot", "new", "mini", *MINI, "--servo", "SG90")
    assert code == 0, err
    assert "mini" in out and "SG90" in out and "L2 6.0 cm" in out
    assert (user_robots_dir() / "mini" / "robot.json").is_file()
    code, out, err = run_main(capsys, "plan", "--robot", "mini", *MINI_GAIT)
    assert code == 0, err
    robot = json.loads(out)["robot"]
    assert (robot["name"], robot["b_m"], robot["l2_m"]) == ("mini", 0.06, 0.06)
    # The same robot by its folder path.
    code, out, _ = run_main(capsys, "plan", "--robot", str(user_robots_dir() / "mini"), *MINI_GAIT)
    assert code == 0 and json.loads(out)["robot"]["name"] == "mini"
    code, out, _ = run_main(capsys, "robot", "list")
    assert code == 0
    assert [line.split("\t")[:2] for line in out.splitlines()] == [
        ["little_quadruped", "built-in"],
        ["mini", "yours"],
    ]


def test_robot_new_refuses_a_taken_name_and_bad_dimensions(capsys):
    assert run_main(capsys, "robot", "new", "mini", *MINI)[0] == 0
    before = _digest(user_robots_dir())
    code, _, err = run_main(capsys, "robot", "new", "mini", *MINI)
    assert_one_line_user_error(code, err, "mini", "already exists")
    code, _, err = run_main(capsys, "robot", "new", "little_quadruped", *MINI)
    assert_one_line_user_error(code, err, "built-in")
    bad = list(MINI)
    bad[bad.index("--b") + 1] = "2"
    code, _, err = run_main(capsys, "robot", "new", "big", *bad)
    assert_one_line_user_error(code, err, "--b", "2 m")
    code, _, err = run_main(capsys, "robot", "new", "mini2", *MINI, "--servo", "NOPE")
    assert_one_line_user_error(code, err, "NOPE", "DS3218MG")
    assert _digest(user_robots_dir()) == before
    # Overwrite replaces it.
    code, out, _ = run_main(capsys, "robot", "new", "mini", *MINI, "--servo", "SG90", "--overwrite")
    assert code == 0 and "SG90" in out


def test_robot_import_prints_what_it_found_then_plan_by_name(capsys):
    code, out, err = run_main(capsys, "robot", "import", str(BUILTIN_URDF), "--name", "copy")
    assert code == 0, err
    for needle in (
        "legs",
        "LF: hip",
        "joint map",
        "knee = LF_knee",
        "joint limits",
        "mass: 1.360 kg",
    ):
        assert needle in out, needle
    assert "warning(s)" in out
    code, out, err = run_main(capsys, "plan", "--robot", "copy")
    assert code == 0, err
    assert json.loads(out)["robot"]["name"] == "copy"
    code, out, _ = run_main(capsys, "robot", "show", "copy")
    assert code == 0 and "robot copy" in out and "b 8.5 cm" in out
    code, out, _ = run_main(capsys, "robot", "show", "copy", "--format", "json")
    model = json.loads(out)
    assert model["library_name"] == "copy" and model["joint_map"]["RH_knee"] == "RH_knee"


def test_robot_import_with_a_map_and_forward(capsys, tmp_path):
    joint_map = tmp_path / "map.json"
    joint_map.write_text(json.dumps({"LF_hip": "LF_hip"}))
    code, out, err = run_main(
        capsys, "robot", "import", str(BUILTIN_URDF), "--name", "mapped", "--map",
        str(joint_map), "--forward", "+x", "--servo", "MG996R",
    )  # fmt: skip
    assert code == 0, err
    assert "facing +x (given)" in out and "servo MG996R" in out


@pytest.mark.parametrize(
    ("content", "extra", "needle"),
    [
        ("<robot name='x'><link name='a'>", (), "malformed XML"),
        (None, (), "cannot read"),
        (BUILTIN_URDF.read_text(), ("--name", "little_quadruped"), "built-in"),
        (BUILTIN_URDF.read_text(), ("--name", "bad/name"), "robot name"),
        (BUILTIN_URDF.read_text().replace('name="RH_knee"', 'name="RH_shoulder"'), (), "RH"),
        (BUILTIN_URDF.read_text(), ("--map", "MAPFILE"), "--map"),
    ],
    ids=["malformed", "unreadable", "builtin name", "bad name", "duplicate joint", "bad map"],
)
def test_robot_import_refusals_are_one_line_and_write_nothing(
    capsys, tmp_path, content, extra, needle
):
    urdf = tmp_path / "robot.urdf"
    if content is not None:
        urdf.write_text(content)
    bad_map = tmp_path / "map.json"
    bad_map.write_text("{not json")
    args = [a.replace("MAPFILE", str(bad_map)) for a in extra]
    code, out, err = run_main(capsys, "robot", "import", str(urdf), *args)
    assert_one_line_user_error(code, err, needle)
    assert out == ""
    assert not user_robots_dir().exists() or not any(user_robots_dir().iterdir())


def test_robot_flag_on_every_subcommand(capsys):
    for command in ("serve", "plan", "simulate", "upload", "export"):
        code, out, _ = run_main(capsys, command, "--help")
        assert code == 0 and "--robot NAME|PATH" in out, command
    code, _, err = run_main(capsys, "plan", "--robot", "nobody")
    assert_one_line_user_error(code, err, "--robot", "unknown robot 'nobody'", "little_quadruped")


def test_export_uses_the_named_robots_servo_map(capsys):
    _saved_robot("twin")
    default = run_main(capsys, "export")
    # The twin's own default gait is derived from its legs: give it the built-in robot's.
    paper = ("--stride", "0.1", "--swing-height", "0.03", "--period", "1", "--body-height", "0.14")
    twin = run_main(capsys, "export", "--robot", "twin", *paper)
    assert default[0] == twin[0] == 0, (default[2], twin[2])
    # Same geometry, servo and gait: the same pulse table, read from the other robot's folder.
    assert default[1].split("#define")[1:] == twin[1].split("#define")[1:]
    (user_robots_dir() / "twin" / SERVO_MAP_FILE).write_text("{}")
    code, _, err = run_main(capsys, "export", "--robot", "twin")
    assert_one_line_user_error(code, err, "servo_map.json")


# --- Session -----------------------------------------------------------------------------------


def test_set_robot_replans_and_tells_listeners():
    session = Session()
    big = load_robot(_saved_robot("big", l2_m=0.12, l3_m=0.12))
    changes: list[SessionChange] = []
    session.subscribe(changes.append)
    # Too long a stride for the built-in robot's legs: infeasible, the paper keeps playing.
    session.update(stride_m=0.22, body_height_m=0.2)
    assert not session.plan.feasible and session.active_plan.params == GaitParams()
    new = session.set_robot(big)
    assert session.robot is big and session.robot_dir == user_robots_dir() / "big"
    assert new is session.plan and new.robot is big and new.feasible
    assert session.active_plan is new
    assert changes[-1].source == "robot" and changes[-1].plan is new
    assert session.servo.robot is big
    # Back to the built-in robot: infeasible again; the active plan is the paper's on it.
    session.set_robot(default_robot())
    assert not session.plan.feasible and session.plan.params.stride_m == 0.22
    assert session.active_plan.feasible and session.active_plan.robot is default_robot()
    assert session.active_plan.params == GaitParams()
    session.servo.disconnect()


def test_set_robot_is_refused_while_streaming():
    session = Session()
    other = load_robot(_saved_robot("other"))
    version = session.version
    session.upload(None)
    try:
        with pytest.raises(StreamError, match="stop the servos"):
            session.set_robot(other)
        assert session.robot is default_robot() and session.version == version
    finally:
        session.stop()
    session.set_robot(other)
    assert session.robot is other
    session.servo.disconnect()


def test_set_robot_takes_the_new_robots_calibration():
    folder = _saved_robot("shifted")
    servo_map = load_servo_map(folder / SERVO_MAP_FILE)
    shifted = servo_map.with_joint("LF_knee", neutral_us=1600.0)
    (folder / SERVO_MAP_FILE).write_text(shifted.to_json())
    session = Session()
    assert session.servo.servo_map.joints["LF_knee"].neutral_us == 1500.0
    session.set_robot(load_robot(folder))
    assert session.servo.servo_map.joints["LF_knee"].neutral_us == 1600.0
    assert session.servo.sim_pose() is not None  # the virtual controller is still connected
    session.servo.disconnect()


# --- calibration and presets in the user's data folder ----------------------------------------


def test_built_in_calibration_saves_to_the_data_folder_and_is_preferred(_isolated_data_dir):
    bundled = _digest(DEFAULT_ROBOT_DIR)
    controller = ServoController()
    controller.connect("sim")
    controller.nudge("RF_hip", neutral_us=1540.0)
    path = controller.save_servo_map()
    controller.disconnect()
    assert path == _isolated_data_dir / "robots" / "little_quadruped" / SERVO_MAP_FILE
    assert path == servo_map_path(DEFAULT_ROBOT_DIR)
    assert _digest(DEFAULT_ROBOT_DIR) == bundled  # the installed package is never written to
    again = ServoController()
    assert again.servo_map.joints["RF_hip"].neutral_us == 1540.0
    # The calibration folder is not a robot of the library, and the name stays the built-in's.
    assert [entry.name for entry in list_robots()] == ["little_quadruped"]
    assert resolve_robot("little_quadruped") == DEFAULT_ROBOT_DIR


def test_api_calibration_save_keeps_the_bundled_file(_isolated_data_dir):
    bundled = _digest(DEFAULT_ROBOT_DIR)
    session = Session()
    client = TestClient(create_app(session, ApiSettings()))
    servo_map = client.get("/api/calibration").json()
    servo_map["joints"]["LH_knee"]["neutral_us"] = 1460.0
    assert client.put("/api/calibration", json=servo_map).status_code == 200
    session.servo.disconnect()
    assert _digest(DEFAULT_ROBOT_DIR) == bundled
    saved = load_servo_map(_isolated_data_dir / "robots" / "little_quadruped" / SERVO_MAP_FILE)
    assert saved.joints["LH_knee"].neutral_us == 1460.0
    fresh = Session()
    assert fresh.servo.servo_map.joints["LH_knee"].neutral_us == 1460.0
    fresh.servo.disconnect()


def test_presets_are_kept_per_robot(_isolated_data_dir):
    slow = GaitParams(period_s=2.0)
    quick = GaitParams(period_s=0.6)
    save_preset("slow", slow)  # the built-in robot
    save_preset("quick", quick, "mini")
    assert list_presets() == list_presets("little_quadruped") == ["slow"]
    assert list_presets("mini") == ["quick"]
    assert load_preset("quick", "mini") == quick
    assert presets_dir("mini") == _isolated_data_dir / "presets" / "mini"
    # A preset saved before presets were per robot (presets/NAME.json) is the built-in robot's.
    assert (_isolated_data_dir / "presets" / "slow.json").is_file()


# --- API ---------------------------------------------------------------------------------------


@pytest.fixture
def api():
    session = Session()
    client = TestClient(create_app(session, ApiSettings()))
    yield session, client
    session.stop()
    session.servo.disconnect()


def test_api_lists_the_library_and_the_current_model(api):
    _, client = api
    _saved_robot("mine")
    robots = client.get("/api/robots").json()
    assert robots["current"] == "little_quadruped"
    assert [(r["name"], r["builtin"], r["current"]) for r in robots["robots"]] == [
        ("little_quadruped", True, True),
        ("mine", False, False),
    ]
    model = client.get("/api/robot/model").json()
    assert model["name"] == "little_quadruped" and model["b_m"] == 0.085
    assert model["joint_map"]["LF_hip"] == "LF_hip" and model["base_link"] == "base_link"
    assert model["joint_limits"]["LF_knee"]["upper_rad"] == 2.356
    assert model["servo"]["stall_torque_nm"] == 2.108 and model["builtin"] is True
    assert "base_rotation" in model
    # The servo link status stays at GET /api/servo-link.
    assert client.get("/api/servo-link").json()["backend"] == "sim"


def test_api_switches_robots(api):
    session, client = api
    _saved_robot("long", l2_m=0.1, l3_m=0.1)
    session.upload(None)
    reply = client.put("/api/robot/model", json={"name": "long"})
    assert reply.status_code == 409 and "stop" in reply.json()["detail"]
    assert session.robot.name == "little_quadruped"
    session.stop()
    reply = client.put("/api/robot/model", json={"name": "long"})
    assert reply.status_code == 200, reply.text
    assert reply.json()["l2_m"] == 0.1 and session.robot.l2_m == 0.1
    assert client.get("/api/plan").json()["robot"]["name"] == "long"
    assert client.get("/api/robots").json()["current"] == "long"
    reply = client.put("/api/robot/model", json={"name": "ghost"})
    assert reply.status_code == 404
    assert "ghost" in reply.json()["detail"] and "little_quadruped, long" in reply.json()["detail"]
    assert client.put("/api/robot/model", json={"name": "../x"}).status_code == 404
    broken = user_robots_dir() / "broken"
    broken.mkdir()
    (broken / "robot.json").write_text(json.dumps({"name": "broken", "urdf": "nope.urdf"}))
    reply = client.put("/api/robot/model", json={"name": "broken"})
    assert reply.status_code == 422 and "nope.urdf" in reply.json()["detail"]
    assert session.robot.name == "long"


def test_api_imports_urdf_text(api):
    session, client = api
    urdf = BUILTIN_URDF.read_text()
    # Over the 64 KiB of every other route, under the import's 1 MiB.
    padded = urdf.replace("</robot>", "<!--" + "x" * 80_000 + "--></robot>")
    reply = client.post("/api/robots/import", json={"urdf": padded, "name": "uploaded"})
    assert reply.status_code == 201, reply.text
    report = reply.json()
    assert report["name"] == "uploaded" and report["joint_map"]["LF_knee"] == "LF_knee"
    assert any("not found" in w for w in report["warnings"])  # no server file read for meshes
    uploaded = load_robot(user_robots_dir() / "uploaded")
    assert uploaded.l2_m == 0.075
    # Its own default gait, derived at import and kept in its folder (app.planning.default_gait).
    assert GaitParams.model_validate(report["default_gait"]) == robot_default_gait(uploaded)
    # The servo check of its stand pose, as `trotter robot import` prints it.
    from app.servo.strength import check_servo

    assert report["servo_check"] == json.loads(json.dumps(check_servo(uploaded).to_dict()))
    assert session.robot.name == "little_quadruped"  # importing does not switch
    assert client.put("/api/robot/model", json={"name": "uploaded"}).status_code == 200
    # The session was at the built-in robot's default: it takes the new robot's.
    assert session.params == robot_default_gait(session.robot) and session.plan.feasible
    reply = client.post("/api/robots/import", json={"urdf": urdf, "name": "uploaded"})
    assert reply.status_code == 409 and "exists" in reply.json()["detail"]
    reply = client.post("/api/robots/import", json={"urdf": urdf, "name": "little_quadruped"})
    assert reply.status_code == 409
    for body, needle in (
        ({"urdf": "<robot"}, "malformed XML"),
        ({"urdf": urdf, "name": "a b"}, "robot name"),
        ({"urdf": urdf, "joint_map": {"LF_hip": "nope"}}, "nope"),
        ({"urdf": urdf, "servo": "XYZ"}, "XYZ"),
    ):
        reply = client.post("/api/robots/import", json=body)
        assert reply.status_code == 422, (body, reply.text)
        assert needle in reply.json()["detail"] and "\n" not in reply.json()["detail"]
    assert [e.name for e in list_robots()] == ["little_quadruped", "uploaded"]
    huge = urdf.replace("</robot>", "<!--" + "x" * 1_100_000 + "--></robot>")
    assert client.post("/api/robots/import", json={"urdf": huge}).status_code == 413
    assert client.put("/api/gait", json={"stride_m": 0.05, "x": "y" * 70_000}).status_code == 413


def test_api_robot_changes_need_the_token_off_loopback():
    session = Session()
    _saved_robot("remote")
    base = "http://192.168.1.5:8000"
    client = TestClient(create_app(session, ApiSettings.for_host("0.0.0.0", token="t")), base)
    urdf = BUILTIN_URDF.read_text()
    try:
        assert client.get("/api/robots").status_code == 200
        assert client.get("/api/robot/model").status_code == 200
        for headers in ({}, bearer("wrong")):
            reply = client.put("/api/robot/model", json={"name": "remote"}, headers=headers)
            assert reply.status_code == 401
            reply = client.post("/api/robots/import", json={"urdf": urdf}, headers=headers)
            assert reply.status_code == 401
        foreign = {**bearer("t"), "Origin": "http://evil.example"}
        assert (
            client.put("/api/robot/model", json={"name": "remote"}, headers=foreign).status_code
            == 403
        )
        assert session.robot.name == "little_quadruped"
        assert [e.name for e in list_robots()] == ["little_quadruped", "remote"]
        reply = client.put("/api/robot/model", json={"name": "remote"}, headers=bearer("t"))
        assert reply.status_code == 200 and session.robot.name == "remote"
        reply = client.post(
            "/api/robots/import", json={"urdf": urdf, "name": "up"}, headers=bearer("t")
        )
        assert reply.status_code == 201
    finally:
        session.servo.disconnect()
