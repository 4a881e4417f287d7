"""app.ui.handles.set_value: viser's value setter, typed."""

from __future__ import annotations

import viser

from app.ui.handles import set_value
from tests.support.browser_helpers import free_port


def test_set_value_is_viser_s_setter():
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        slider = server.gui.add_slider("Stride (cm)", 0.0, 15.0, 0.5, initial_value=10.0)
        dropdown = server.gui.add_dropdown("Gait", ("trot", "walk"), initial_value="trot")
        progress = server.gui.add_progress_bar(0.0)
        seen = []
        slider.on_update(lambda _: seen.append(slider.value))
        set_value(slider, 7.5)
        set_value(slider, 7.5)  # unchanged: viser sends nothing and calls nobody
        set_value(dropdown, "walk")
        set_value(progress, 40.0)
        assert (slider.value, dropdown.value, progress.value) == (7.5, "walk", 40.0)
        assert seen == [7.5]
    finally:
        server.stop()
