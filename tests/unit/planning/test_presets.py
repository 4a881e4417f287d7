"""Gait presets: JSON files in the per-user data folder; bad files change nothing."""

from __future__ import annotations

import json

import pytest

from app.planning.gait import GaitParams
from app.planning.presets import (
    PRESET_FORMAT,
    PresetError,
    list_presets,
    load_preset,
    presets_dir,
    save_preset,
)
from app.runtime.session import Session
from tests.support.browser_helpers import running_designer


def test_save_and_load_round_trip(_isolated_data_dir):
    params = GaitParams(stride_m=0.07, swing_height_m=0.02, keyframes=40)
    path = save_preset("slow trot", params)
    assert path.parent == presets_dir() and str(path).startswith(str(_isolated_data_dir))
    assert list_presets() == ["slow trot"]
    assert load_preset("slow trot") == params
    assert json.loads(path.read_text())["format"] == PRESET_FORMAT


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("{not json", "not valid JSON"),
        ('{"format": "someone-elses/1", "params": {}}', "not a Trotter gait preset"),
        ("[1, 2, 3]", "not a Trotter gait preset"),
        (
            json.dumps({"format": PRESET_FORMAT, "params": {"period_s": -1}}),
            "params.period_s",
        ),
        (json.dumps({"format": PRESET_FORMAT, "params": {"wings": 2}}), "params.wings"),
    ],
)
def test_corrupt_or_foreign_files_are_refused_in_one_line(text, expected):
    presets_dir().mkdir(parents=True)
    (presets_dir() / "bad.json").write_text(text)
    with pytest.raises(PresetError) as caught:
        load_preset("bad")
    assert expected in str(caught.value) and "\n" not in str(caught.value)


@pytest.mark.parametrize("name", ["", "../escape", "a/b", "x" * 65, ".hidden"])
def test_unsafe_names_are_refused(name):
    with pytest.raises(PresetError):
        save_preset(name, GaitParams())


def test_designer_loading_a_corrupt_preset_shows_a_message_and_changes_nothing():
    session = Session(params=GaitParams(stride_m=0.08))
    presets_dir().mkdir(parents=True)
    (presets_dir() / "broken.json").write_text('{"format": "trotter-gait-preset/1", "params": 3}')
    with running_designer(session) as designer:
        before = session.params
        designer.presets.saved.options = ["broken"]
        designer.presets.saved.value = "broken"
        designer._on_load_preset(None)
        assert "Not loaded" in designer.presets.message.content
        assert session.params == before


def test_designer_save_then_load_applies_the_preset():
    session = Session()
    with running_designer(session) as designer:
        session.update(stride_m=0.06)
        designer.presets.name.value = "short"
        designer._on_save_preset(None)
        assert "Saved" in designer.presets.message.content
        session.reset()
        designer.presets.saved.value = "short"
        designer._on_load_preset(None)
        assert session.params.stride_m == 0.06
        assert designer.gait.sliders["stride_m"].value == pytest.approx(6.0)
