"""End to end: the designer served by viser, driven in real headless Chromium via Playwright."""

from __future__ import annotations

import io
import os
import threading
from pathlib import Path

import numpy as np
import pytest
import viser.transforms as tf
from PIL import Image

from app.model.kinematics import leg_chain_points
from app.model.robot import LEGS
from app.planning.gait import GaitParams, pose_at
from app.runtime.session import Session
from app.ui.designer import Designer
from tests.support.browser_helpers import (
    canvas_is_rendered,
    canvas_screenshot,
    open_designer,
    running_designer,
    slider_root,
    slider_thumb,
    slider_value,
    wait_until,
)

pytestmark = pytest.mark.browser

LABELS = (
    "Stride (cm)",
    "Swing height (cm)",
    "Period (s)",
    "Duty (% support)",
    "Body height (cm)",
    "Keyframes per cycle",
    "Playback speed (×)",
    "Time in cycle (s)",
    "Treadmill (keep the body centred)",
)
SCREENSHOT = Path(__file__).resolve().parents[2] / "static" / "designer.png"


def test_controls_are_present(chromium):
    with running_designer() as designer:
        page = open_designer(chromium, designer)
        page.get_by_text("Joint angles over one cycle (°)").wait_for()
        text = page.inner_text("body")
        for label in (*LABELS, "Pause", "Reset to the paper's experiment", "Body speed:"):
            assert label in text, label
        assert page.locator('[role="slider"]').count() >= 8
        page.close()


def test_stride_change_in_page_replans_on_server(chromium):
    session = Session()
    with running_designer(session, playing=False) as designer:
        page = open_designer(chromium, designer)
        before = session.plan
        thumb = slider_thumb(page, "Stride (cm)")
        thumb.focus()
        for _ in range(4):  # 0.5 cm a step
            thumb.press("ArrowRight")
        wait_until(lambda: abs(session.params.stride_m - 0.12) < 1e-9, what="stride 12 cm")
        after = session.plan
        assert after is not before
        assert after.params.stride_m == pytest.approx(0.12)
        assert after.body_speed_mps == pytest.approx(0.12)
        assert (after.feet_body_m != before.feet_body_m).any()
        assert slider_value(page, "Stride (cm)") == pytest.approx(12.0)
        page.get_by_text("12.0 cm/s").wait_for()
        page.close()


def test_tabs_share_state(chromium):
    session = Session()
    with running_designer(session, playing=False) as designer:
        first = open_designer(chromium, designer)
        second = open_designer(chromium, designer)
        thumb = slider_thumb(first, "Keyframes per cycle")
        thumb.focus()
        thumb.press("ArrowRight")
        wait_until(lambda: session.params.keyframes == 21, what="keyframes 21")
        wait_until(lambda: slider_value(second, "Keyframes per cycle") == 21, what="second tab")
        session.update(source="api", period_s=1.5)  # a change from outside the UI
        wait_until(lambda: slider_value(first, "Period (s)") == 1.5, what="period in tab 1")
        later = open_designer(chromium, designer)
        assert slider_value(later, "Keyframes per cycle") == 21
        assert slider_value(later, "Period (s)") == 1.5
        for page in (first, second, later):
            page.close()


def test_infeasible_setting_is_named_and_last_feasible_keeps_playing(chromium):
    session = Session()
    with running_designer(session) as designer:
        page = open_designer(chromium, designer)
        feasible = session.active_plan
        thumb = slider_thumb(page, "Swing height (cm)")
        thumb.focus()
        thumb.press("End")  # 8 cm: beyond the knee and shoulder limits
        wait_until(lambda: not session.plan.feasible, what="an infeasible plan")
        assert session.active_plan is feasible
        page.get_by_text("INFEASIBLE").wait_for()
        first = session.plan.problems[0]
        page.get_by_text(first.message).wait_for()
        assert first.leg in first.message and "frame" in first.message
        assert designer.scene.red_legs == session.plan.infeasible_legs
        page.get_by_role("button", name="Reset to the paper's experiment").click()
        wait_until(lambda: session.plan.feasible, what="reset")
        page.get_by_text("Feasible", exact=True).wait_for()
        page.close()


# The right front knee mirrored (it points forward): at a 6 cm swing only that leg's shoulder
# passes its limit, at 3 cm every leg is feasible. The others, unmirrored, stay feasible at 6 cm.
MIRRORED_RF_KNEE = GaitParams(
    stride_m=0.15, swing_height_m=0.03, period_s=2.0, duty=0.75, body_height_m=0.15,
    keyframes=10, knee_sign=(1, -1, 1, 1),
)  # fmt: skip
ONLY_RF_INFEASIBLE = {"swing_height_m": 0.06}
RF = LEGS.index("RF")


def shown_joint_quaternions(designer: Designer) -> np.ndarray:
    """(4, 3, 4) wxyz of the frame each joint turns, as the designer's scene holds them."""
    urdf = designer.scene.urdf
    by_child = {frame.name.rsplit("/", 1)[-1]: frame for frame in urdf._joint_frames}
    names = designer.session.robot.joint_names
    return np.array([by_child[urdf._urdf.joint_map[n].child].wxyz for n in names]).reshape(4, 3, 4)


def joint_quaternions(designer: Designer, angles_rad: np.ndarray) -> np.ndarray:
    """(4, 3, 4) wxyz of each joint's frame at ``angles_rad``: its URDF origin, then the turn
    about its axis, worked out here from the URDF on its own."""
    urdf = designer.scene.urdf._urdf
    out = []
    for name, angle in zip(designer.session.robot.joint_names, angles_rad.reshape(12), strict=True):
        joint = urdf.joint_map[name]
        origin = tf.SO3.from_matrix(np.asarray(joint.origin)[:3, :3])
        out.append((origin @ tf.SO3.exp(np.asarray(joint.axis) * angle)).wxyz)
    return np.array(out).reshape(4, 3, 4)


def same_rotations(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per joint: whether two arrays of quaternions are the same rotation (q and -q alike)."""
    return np.abs(np.sum(a * b, axis=-1)) > 1.0 - 1e-9


def red_mask(png_bytes: bytes) -> np.ndarray:
    """Pixels of the designer's problem red, lit or in shade (hue within 12° of red); not the
    orange of the RF foot path and the ghost robot, 30° away."""
    hsv = np.asarray(Image.open(io.BytesIO(png_bytes)).convert("HSV")).astype(float)
    hue_deg = hsv[..., 0] * 360.0 / 255.0
    return ((hue_deg < 12.0) | (hue_deg > 348.0)) & (hsv[..., 1] > 128) & (hsv[..., 2] > 60)


def project(camera, points_world: np.ndarray, view: dict[str, float]) -> np.ndarray:
    """Pixel (x, y) of world points in the canvas's screenshot, ``(..., 2)`` (viser's camera:
    OpenCV axes, the vertical field of view). ``view`` is the canvas's box on the page: the
    size the camera reports is the one it renders at, which viser lowers when the page draws
    slowly (766 × 700 for an 876 × 800 canvas, seen on a loaded machine)."""
    rotation = tf.SO3(np.asarray(camera.wxyz)).as_matrix()
    in_camera = (points_world - np.asarray(camera.position)) @ rotation
    focal_px = view["height"] / 2.0 / np.tan(camera.fov / 2.0)
    centre = np.array([view["width"], view["height"]]) / 2.0
    return focal_px * in_camera[..., :2] / in_camera[..., 2:3] + centre


def along_the_leg(chain_world: np.ndarray, samples: int = 24) -> np.ndarray:
    """Points along a leg's shoulder-knee-foot line, ``(2 * samples, 3)``, ends left out."""
    s = np.linspace(0.1, 0.9, samples)[:, None]
    shoulder, knee, foot = chain_world[1], chain_world[2], chain_world[3]
    return np.concatenate([shoulder + s * (knee - shoulder), knee + s * (foot - knee)])


def foot_ball_centre(chain_world: np.ndarray) -> np.ndarray:
    """The centre of the foot's ball (9 mm radius, resting on the foot point, up the shank)."""
    knee, foot = chain_world[2], chain_world[3]
    return foot + 0.009 * (knee - foot) / np.linalg.norm(knee - foot)


def drawn_frames(page, count: int) -> None:
    """Return once the page has drawn ``count`` more animation frames."""
    page.evaluate(
        """count => new Promise(done => {
            const next = left => left ? requestAnimationFrame(() => next(left - 1)) : done();
            next(count);
        })""",
        count,
    )


def red_share(mask: np.ndarray, pixels: np.ndarray) -> float:
    """The share of these pixel positions that are red (each with its 3×3 neighbours)."""
    red = 0
    for x, y in np.round(pixels).astype(int):
        red += bool(mask[y - 1 : y + 2, x - 1 : x + 2].any())
    return red / len(pixels)


@pytest.mark.view_3d
def test_only_the_infeasible_leg_is_red_and_the_last_feasible_pose_plays(chromium):
    """One mirrored knee makes one leg infeasible: the designer must keep drawing the last
    feasible gait, pose for pose, with that leg alone in red, on the server and in the page."""
    session = Session(params=MIRRORED_RF_KNEE)
    with running_designer(session, environment_map=True, playing=False) as designer:
        page = open_designer(chromium, designer, width=1280, height=800)
        canvas = page.locator("canvas").first
        canvas.wait_for()
        view = canvas.bounding_box()
        # Scrub to mid-swing of RF (its swing is 0.5-1.0 s of the 2 s cycle), where a 6 cm
        # swing would put its foot 3 cm higher than the feasible 3 cm swing does.
        time_root = slider_root(page, "Time in cycle (s)")
        time_root.scroll_into_view_if_needed()  # the gait folder above it grows with features
        time_slider = time_root.bounding_box()
        page.mouse.click(
            time_slider["x"] + 0.375 * time_slider["width"],
            time_slider["y"] + time_slider["height"] / 2,
        )
        wait_until(lambda: 0.6 < designer.playback.time.value < 0.9, what="scrubbed to swing")
        t_s = designer.playback.time.value
        feasible = session.active_plan
        assert feasible.feasible and designer.scene.red_legs == frozenset()

        session.update(source="api", **ONLY_RF_INFEASIBLE)
        infeasible = session.plan
        assert infeasible.infeasible_legs == {"RF"} and session.active_plan is feasible
        wait_until(lambda: designer.scene.red_legs == {"RF"}, what="RF drawn red")
        page.get_by_text("Leg RF is drawn in red").wait_for()
        page.get_by_text(infeasible.problems[0].message).wait_for()

        # The server's scene: the last feasible pose at t, RF's meshes swapped for red ones.
        shown = pose_at(feasible.params, session.robot, t_s)
        other = pose_at(infeasible.params, session.robot, t_s)
        held = shown_joint_quaternions(designer)
        assert same_rotations(held, joint_quaternions(designer, shown.joint_angles_rad[0])).all()
        played_instead = joint_quaternions(designer, other.joint_angles_rad[0])
        assert not same_rotations(held[RF], played_instead[RF]).all()  # the check can tell
        np.testing.assert_allclose(designer.scene.base.position, shown.body_world_m[0], atol=1e-6)
        for leg in LEGS:
            red = leg == "RF"
            assert all(h.visible == red for h in designer.scene.red_leg_meshes[leg]), leg
            assert all(h.visible != red for h in designer.scene.leg_meshes[leg]), leg

        # The page, from the designer's camera on the right: RF is red where the feasible pose
        # puts it (its foot too, not 3 cm higher where the infeasible pose would), RH and LH
        # are not. LF hides behind RF from here.
        camera = next(iter(designer.server.get_clients().values())).camera
        chains = leg_chain_points(shown.joint_angles_rad[0], session.robot) + shown.body_world_m
        other_chain = leg_chain_points(other.joint_angles_rad[0], session.robot)[RF]
        other_chain = other_chain + other.body_world_m[0]
        foot_px = project(camera, foot_ball_centre(chains[RF])[None], view)
        other_foot_px = project(camera, foot_ball_centre(other_chain)[None], view)
        assert np.linalg.norm(foot_px - other_foot_px) > 10.0  # the page can tell them apart

        def right_view() -> dict[str, float]:
            mask = red_mask(canvas.screenshot())
            shares = {
                leg: red_share(mask, project(camera, along_the_leg(chains[i]), view))
                for i, leg in enumerate(LEGS)
            }
            shares["RF foot"] = red_share(mask, foot_px)
            shares["RF foot, infeasible pose"] = red_share(mask, other_foot_px)
            return shares

        wait_until(lambda: right_view()["RF"] > 0.9, what="RF red in the page")
        shares = right_view()
        assert shares["RF"] > 0.9 and shares["RF foot"] == 1.0, shares
        assert shares["RH"] < 0.1 and shares["LH"] < 0.1, shares
        assert shares["RF foot, infeasible pose"] == 0.0, shares

        # From the left, where LF and LH are nearest: neither is red.
        target = shown.body_world_m[0] * [1, 0, 0] + [0.0, 0.75, 0.35]
        moved = threading.Event()  # the page reports the camera it now draws from
        camera.on_update(
            lambda cam: moved.set() if np.allclose(cam.position, target, atol=1e-3) else None
        )
        with designer.server.atomic():
            camera.position = target
            camera.look_at = shown.body_world_m[0] * [1, 0, 0] + [0.0, 0.0, 0.07]
        wait_until(moved.is_set, what="the page to take the left camera")
        drawn_frames(page, 2)  # drawn from there

        def left_view() -> dict[str, float]:
            mask = red_mask(canvas.screenshot())
            return {
                leg: red_share(mask, project(camera, along_the_leg(chains[LEGS.index(leg)]), view))
                for leg in ("LF", "LH")
            }

        # On a loaded machine the page may report the camera before it draws from it.
        wait_until(lambda: max(left_view().values()) < 0.1, what="LF and LH not red from the left")

        page.get_by_role("button", name="Reset to the paper's experiment").click()
        wait_until(lambda: designer.scene.red_legs == frozenset(), what="no red leg")
        page.get_by_text("Feasible", exact=True).wait_for()
        # The 3D view left of the tabs, above the control panel (with its red STOP) and the
        # axes gizmo (whose x axis is red).
        panel_top = page.get_by_text("Trotter", exact=True).bounding_box()["y"] - 20
        rows = int(min(700, panel_top - view["y"]))
        assert rows > 400, rows  # the robot is above it
        wait_until(lambda: not red_mask(canvas.screenshot())[:rows, :870].any(),
                   what="no red left in the 3D view")  # fmt: skip
        page.close()


@pytest.mark.view_3d
def test_screenshot_shows_a_rendered_robot(chromium, tmp_path):
    # Retaking the README's picture, the designer is as users see it, playing and lit by
    # viser's HDRI; else paused and without it, as `trotter serve --paused` may open: software
    # WebGL spends ~8 s prefiltering the HDRI (the red-leg test draws with it), and a playing
    # preview makes every screenshot wait.
    as_users_see_it = bool(os.environ.get("TROTTER_UPDATE_SCREENSHOT"))
    with running_designer(environment_map=as_users_see_it, playing=as_users_see_it) as designer:
        page = open_designer(chromium, designer, width=1280, height=800)
        page.locator("canvas").first.wait_for()
        # The meshes load, then the view is drawn.
        wait_until(lambda: canvas_is_rendered(canvas_screenshot(page))[0], what="a drawn view")
        # viser's "Software WebGL rendering detected" notice is about this headless browser.
        notice = page.get_by_text("Software WebGL rendering detected")
        if notice.count():
            page.locator(".mantine-Notification-closeButton").first.click()
            notice.wait_for(state="hidden")
        shot = page.screenshot(path=str(tmp_path / "designer.png"))
        rendered, detail = canvas_is_rendered(canvas_screenshot(page))
        assert rendered, f"the 3D canvas looks blank: {detail}"
        if as_users_see_it:
            SCREENSHOT.write_bytes(shot)
        page.close()


def test_blank_canvas_detector_rejects_a_blank_image(tmp_path):
    import io

    from PIL import Image

    buffer = io.BytesIO()
    Image.new("RGB", (400, 300), (255, 255, 255)).save(buffer, format="PNG")
    assert not canvas_is_rendered(buffer.getvalue())[0]
