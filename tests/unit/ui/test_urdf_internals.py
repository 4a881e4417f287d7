"""app.ui.urdf_internals: the fenced read of what viser's ViserUrdf drew."""

from __future__ import annotations

import re
import types

import pytest
import viser

from app.model.robot import default_robot
from app.ui.fast_urdf import FastViserUrdf
from app.ui.urdf_internals import ViserUrdfUnsupportedError, read_urdf_drawing
from tests.support.browser_helpers import free_port


def test_this_viser_s_drawing_is_read_whole():
    robot = default_robot()
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        urdf = FastViserUrdf(server, robot.urdf_path, root_node_name="/robot")
        drawing = read_urdf_drawing(urdf)
        model = drawing.model
        assert set(drawing.frame_of_joint) == set(model.joint_map)
        for name, frame in drawing.frame_of_joint.items():
            assert frame.name.endswith("/" + model.joint_map[name].child)
        assert set(robot.urdf_joint_names) <= set(drawing.frame_of_joint)
        assert len(drawing.meshes) == len(model.scene.geometry) > 0
        assert drawing.scale == 1.0
        assert urdf.drawing.frame_of_joint == drawing.frame_of_joint  # read as it was built
    finally:
        server.stop()


def _moved(**parts):
    urdf = {
        "_urdf": types.SimpleNamespace(joint_map={}, scene=None),
        "_joint_map_values": [],
        "_joint_frames": [],
        "_meshes": [],
        "_scale": 1.0,
    }
    urdf.update(parts)
    return types.SimpleNamespace(**{key: value for key, value in urdf.items() if value != "gone"})


@pytest.mark.parametrize(
    "parts",
    [
        {"_joint_frames": "gone"},
        {"_meshes": "gone"},
        {"_scale": "gone"},
        {"_urdf": types.SimpleNamespace(joint_map={})},
        {"_joint_map_values": [types.SimpleNamespace(name="hip")]},  # no frame for it
        {"_joint_frames": ({}, {})},
    ],
)
def test_a_viser_that_moved_its_internals_fails_loudly(parts):
    assert read_urdf_drawing(_moved()).frame_of_joint == {}  # the stand-in itself reads
    version = re.escape(viser.__version__)
    with pytest.raises(ViserUrdfUnsupportedError, match=rf"viser {version} .*urdf_internals"):
        read_urdf_drawing(_moved(**parts))
