"""Set a viser GUI input's value, typed: the one place that tells mypy viser's setter exists.

viser's ``value`` property takes ``T | np.ndarray`` in its setter but returns ``T``, and mypy
reads such a property as read-only ("Property "value" ... is read-only"), so every
``handle.value = x`` would need its own ``type: ignore``. ``set_value`` does the same
assignment, with the value checked against the handle's type. If viser's typing is fixed, mypy
reports the ignore here as unused (``warn_unused_ignores``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, TypeVar

if TYPE_CHECKING:  # viser's base of every input handle, buttons and progress bars included
    from viser._gui_handles import _GuiInputHandle

T = TypeVar("T")


def set_value(handle: _GuiInputHandle[T], value: T) -> None:
    """``handle.value = value``: viser's setter, which sends it to every page when it changed
    and runs the handle's ``on_update`` callbacks."""
    handle.value = value  # type: ignore[misc]  # mypy reads viser's setter as read-only
