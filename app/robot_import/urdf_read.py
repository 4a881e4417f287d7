"""The URDF reader of ``app.model.urdf_tree`` for the importer: its errors as ``RobotImportError``.

The importer reports every problem of a file it cannot import as ``RobotImportError`` (a
``RobotFolderError``); the reader, which planning shares, has its own ``UrdfTreeError``. The
message, one line naming the file and the element, is the reader's.
"""

from __future__ import annotations

from lxml import etree

from app.model.urdf_tree import UrdfTree, UrdfTreeError, parse_document, tree_from_document
from app.robot_import.errors import RobotImportError


def read_tree(data: bytes, label: str) -> UrdfTree:
    """The checked robot tree of URDF bytes; ``label`` names the file in errors."""
    try:
        return tree_from_document(parse_document(data, label), label)
    except UrdfTreeError as exc:
        raise RobotImportError(str(exc)) from None


def reread_tree(document: etree._ElementTree, label: str) -> UrdfTree:
    """The checked robot tree of a document already parsed (and edited)."""
    try:
        return tree_from_document(document, label)
    except UrdfTreeError as exc:
        raise RobotImportError(str(exc)) from None
