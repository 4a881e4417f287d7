"""Send the poses of many viser scene frames in one vectorised step.

viser's ``handle.wxyz = q`` and ``handle.position = p`` setters each run ``np.allclose`` against
the stored value before they queue their message: about 50 µs a call on this machine, most of
the cost of moving a 12-joint robot at 60 Hz. ``send_orientations`` and ``send_positions`` do the
comparison once for all frames, then update each moved handle's stored value and queue the same
``SetOrientationMessage`` / ``SetPositionMessage`` the setter would.

That path uses viser internals (``handle._impl`` and its scene API's ``_queue_scene_message``);
when they are missing (another viser version) it falls back to the public setters, so behaviour
never changes, only speed. ``tests/unit/ui/test_frame_poses.py`` checks both paths send the same
messages.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import viser
from viser import _messages

# Same test as viser's setters: np.allclose's defaults.
_RTOL = 1e-5
_ATOL = 1e-8


def fast_path_available(frame: viser.SceneNodeHandle) -> bool:
    """Whether ``frame`` has the viser internals the fast path needs and is not removed (a
    removed node goes through viser's setter, which refuses the write)."""
    impl = getattr(frame, "_impl", None)
    return (
        impl is not None
        and getattr(impl, "removed", True) is False
        and isinstance(getattr(impl, "wxyz", None), np.ndarray)
        and isinstance(getattr(impl, "position", None), np.ndarray)
        and callable(getattr(getattr(impl, "api", None), "_queue_scene_message", None))
    )


def _moved(current: np.ndarray, new: np.ndarray) -> np.ndarray:
    return ~np.all(np.abs(new - current) <= _ATOL + _RTOL * np.abs(current), axis=1)


def send_orientations(frames: Sequence[viser.SceneNodeHandle], wxyz: np.ndarray) -> int:
    """Set ``frames[i].wxyz = wxyz[i]`` for every frame that moved; returns how many were sent
    (all of them on the fallback path, whose setters make their own checks)."""
    return _send(frames, wxyz, "wxyz", _messages.SetOrientationMessage)


def send_positions(frames: Sequence[viser.SceneNodeHandle], positions: np.ndarray) -> int:
    """Set ``frames[i].position = positions[i]`` for every frame that moved; returns how many
    were sent (as ``send_orientations``)."""
    return _send(frames, positions, "position", _messages.SetPositionMessage)


def _send(
    frames: Sequence[viser.SceneNodeHandle], values: np.ndarray, field: str, message_type: type
) -> int:
    width = 4 if field == "wxyz" else 3
    values = np.asarray(values, dtype=np.float64).reshape(len(frames), width)
    if not all(fast_path_available(frame) for frame in frames):
        for frame, value in zip(frames, values, strict=True):
            setattr(frame, field, value)
        return len(frames)
    current = np.array([getattr(frame._impl, field) for frame in frames])
    moved = np.flatnonzero(_moved(current, values))
    for i in moved.tolist():
        impl = frames[i]._impl
        getattr(impl, field)[:] = values[i]
        impl.api._queue_scene_message(message_type(impl.name, tuple(values[i].tolist())))
    return len(moved)
