"""The designer's preview on a real viser server: it plays from the start, or opens paused
(``trotter --paused``) and holds its pose until Play; its scene is lit by an HDRI environment
unless the designer is asked not to (the browser tests that do not look at the picture)."""

from __future__ import annotations

import numpy as np

from app.runtime.session import Session
from tests.support.browser_helpers import running_designer, wait_until
from tests.support.viser_client import environment_maps

TICKS = 10


def _wait_for_ticks(designer, count: int) -> None:
    start = len(designer.tick_times_s)
    wait_until(lambda: len(designer.tick_times_s) >= start + count, what=f"{count} ticks")


def test_the_designer_plays_from_the_start():
    with running_designer(Session()) as designer:
        assert designer.playing and designer.playback.play.label == "Pause"
        wait_until(lambda: designer._t_s > 0.05, what="the preview to move")


def test_a_designer_opened_paused_holds_its_pose_until_play():
    with running_designer(Session(), playing=False) as designer:
        assert not designer.playing and designer.playback.play.label == "Play"
        _wait_for_ticks(designer, TICKS)
        assert designer._t_s == 0.0
        held = np.array(designer.scene.base.position)
        _wait_for_ticks(designer, TICKS)
        np.testing.assert_array_equal(designer.scene.base.position, held)

        designer.set_playing(True)
        assert designer.playback.play.label == "Pause"
        wait_until(
            lambda: not np.array_equal(designer.scene.base.position, held),
            what="the body to move once playing",
        )


def test_the_scene_keeps_viser_s_environment_light_unless_asked_not_to():
    with running_designer(Session(), environment_map=True) as designer:
        # viser's default HDRI, as users see it
        assert environment_maps(designer.url.replace("http", "ws")) == []
    with running_designer(Session(), environment_map=False) as designer:
        (unlit,) = environment_maps(designer.url.replace("http", "ws"))
        assert unlit["hdri_data"] is None
