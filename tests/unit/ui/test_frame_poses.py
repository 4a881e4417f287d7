"""Batched frame poses: the same messages as viser's own setters, nothing for unmoved frames."""

from __future__ import annotations

import msgspec
import numpy as np
import pytest
import viser
import zstandard

from app.ui.frame_poses import fast_path_available, send_orientations, send_positions
from tests.support.browser_helpers import free_port

FRAMES = 5


def _recorded_pose_messages(serializer) -> list[tuple[str, str, tuple[float, ...]]]:
    """Decode a viser recording (the .viser format) into its pose messages, in order."""
    data = zstandard.ZstdDecompressor().decompress(serializer.serialize()[8:])
    size = int.from_bytes(data[:8], "little")
    recording = msgspec.msgpack.decode(data[8 : 8 + size])
    poses = []
    for _, message in recording["messages"]:
        if message["type"] == "SetOrientationMessage":
            poses.append(("wxyz", message["name"], tuple(message["wxyz"])))
        elif message["type"] == "SetPositionMessage":
            poses.append(("position", message["name"], tuple(message["position"])))
    return poses


def _under(poses, prefix: str) -> list[tuple[str, str, tuple[float, ...]]]:
    mine = [pose for pose in poses if pose[1].startswith(prefix)]
    return [(kind, name.removeprefix(prefix), value) for kind, name, value in mine]


def _random_unit_quaternions(rng, count: int) -> np.ndarray:
    q = rng.normal(size=(count, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_batched_poses_send_what_the_setters_send_and_skip_unmoved_frames():
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        by_setter = [server.scene.add_frame(f"/setter/{i}", show_axes=False) for i in range(FRAMES)]
        batched = [server.scene.add_frame(f"/batched/{i}", show_axes=False) for i in range(FRAMES)]
        assert fast_path_available(batched[0])
        serializer = server.get_scene_serializer()
        rng = np.random.default_rng(3)
        for _ in range(4):
            wxyz = _random_unit_quaternions(rng, FRAMES)
            positions = rng.uniform(-1, 1, (FRAMES, 3))
            wxyz[0] = by_setter[0].wxyz  # one frame keeps its orientation: no message for it
            for frame, q, p in zip(by_setter, wxyz, positions, strict=True):
                frame.wxyz = q
                frame.position = p
            assert send_orientations(batched, wxyz) == FRAMES - 1
            assert send_positions(batched, positions) == FRAMES
            for a, b in zip(by_setter, batched, strict=True):
                np.testing.assert_array_equal(a.wxyz, b.wxyz)  # the handles agree too
                np.testing.assert_array_equal(a.position, b.position)
        assert send_orientations(batched, np.array([f.wxyz for f in batched])) == 0
        assert send_positions(batched, np.array([f.position for f in batched]) + 1e-12) == 0

        poses = _recorded_pose_messages(serializer)
        setter, fast = _under(poses, "/setter/"), _under(poses, "/batched/")
        assert len(setter) > 0
        assert sorted(fast) == sorted(setter)
    finally:
        server.stop()


def test_a_removed_frame_is_refused_as_viser_refuses_it():
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        frames = [server.scene.add_frame(f"/f/{i}", show_axes=False) for i in range(2)]
        frames[1].remove()
        assert not fast_path_available(frames[1])
        with pytest.raises(RuntimeError, match="removed"):
            send_orientations(frames, np.array([[0.0, 1.0, 0.0, 0.0]] * 2))
    finally:
        server.stop()


class _PlainHandle:
    """A handle without viser's internals: the public-setter fallback must be used."""

    def __init__(self) -> None:
        self.wxyz = np.array([1.0, 0.0, 0.0, 0.0])
        self.position = np.zeros(3)


def test_handles_without_viser_internals_fall_back_to_the_setters():
    handles = [_PlainHandle(), _PlainHandle()]
    assert not fast_path_available(handles[0])
    wxyz = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    assert send_orientations(handles, wxyz) == 2
    assert send_positions(handles, np.eye(3)[:2]) == 2
    np.testing.assert_array_equal([h.wxyz for h in handles], wxyz)
    np.testing.assert_array_equal([h.position for h in handles], np.eye(3)[:2])
