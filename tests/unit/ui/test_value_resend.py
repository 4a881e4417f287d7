"""app.ui.value_resend: the fenced use of viser's internals that re-sends a slider's value."""

from __future__ import annotations

import types

import pytest
import viser

from app.ui.value_resend import ValueResendUnsupportedError, check_value_resend, resend_value
from tests.support.browser_helpers import free_port


def test_resend_queues_the_held_value_on_this_viser():
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        slider = server.gui.add_slider("Stride (cm)", 0.0, 15.0, 0.5, 10.0)
        check_value_resend(slider)
        sent = []
        interface = slider._impl.gui_api._websock_interface
        original = interface.queue_message
        interface.queue_message = lambda message: (sent.append(message), original(message))
        slider._impl.value = 7.5  # as a page's move stores it, before viser broadcasts it
        resend_value(slider)
        interface.queue_message = original
        assert [(m.uuid, m.updates) for m in sent] == [(slider._impl.uuid, {"value": 7.5})]
    finally:
        server.stop()


def test_a_viser_that_moved_its_internals_fails_loudly():
    moved = types.SimpleNamespace(_impl=types.SimpleNamespace(uuid="x", value=1.0))
    with pytest.raises(ValueResendUnsupportedError, match=r"app\.ui\.value_resend"):
        check_value_resend(moved)
