"""Send a GUI input's value to every client again: a fenced use of viser's internals.

Why: viser takes a page's slider move on its event loop in two steps, with the value stored
first and the broadcast to the other pages after it. A value the designer sets from another
thread in between (an API change landing at that moment) is queued to every page, and then the
page's stale value, broadcast a moment later, overwrites it in viser's coalescing message
buffer. The server and the session then hold the API's value while every page shows the page's
(the soak test caught it). The slider's callback runs on the event loop after that broadcast,
so sending the stored value once more from there makes every page show what the server holds.

viser has no public way to send a value that it believes unchanged (its setter skips it), so
this reaches into ``handle._impl``. ``check_value_resend`` runs at the designer's start and
raises ``ValueResendUnsupportedError`` if a viser upgrade moved any of it, so the designer
fails loudly instead of leaving pages out of step (``tests/unit/ui/test_value_resend.py``).
"""

from __future__ import annotations

from typing import Any

import viser
from viser import _messages

from app.core.errors import TrotterError


class ValueResendUnsupportedError(TrotterError, RuntimeError):
    """This viser keeps a GUI input's value or its message queue elsewhere."""


def _parts(handle: Any) -> tuple[Any, Any, Any]:
    impl = handle._impl
    return impl, impl.gui_api._websock_interface, _messages.GuiUpdateMessage


def check_value_resend(handle: Any) -> None:
    """Raise ``ValueResendUnsupportedError`` unless ``resend_value`` works on ``handle``."""
    try:
        impl, interface, message = _parts(handle)
        impl.uuid, impl.value  # noqa: B018  # attribute access is the check
        if not callable(interface.queue_message):
            raise TypeError("queue_message is not callable")
    except (AttributeError, TypeError) as exc:
        raise ValueResendUnsupportedError(
            f"viser {viser.__version__} moved what app.ui.value_resend uses ({exc}): "
            "update that module"
        ) from None
    del message


def resend_value(handle: Any) -> None:
    """Queue ``handle``'s stored value to every client, even if viser thinks it unchanged."""
    impl, interface, message = _parts(handle)
    interface.queue_message(message(impl.uuid, {"value": impl.value}))
