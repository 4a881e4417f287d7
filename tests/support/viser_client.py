"""A websocket client that speaks viser's wire protocol, to try what a foreign page could do
and to watch what an early tab receives.

It connects as viser's browser client does (its ``viser-v<version>`` subprotocol), decodes the
messages the server sends (zstd-compressed msgpack), finds a GUI element by label, and sends
what a browser sends when the user moves it: a camera message, then a ``GuiUpdateMessage``.
``SceneWatcher`` only listens, and notes when each mesh arrives.
"""

from __future__ import annotations

import threading
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import msgspec
import viser
import zstandard
from viser import _messages
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import ClientConnection, connect

SUBPROTOCOL = f"viser-v{viser.__version__}"


def decode_frame(raw: bytes) -> list[dict]:
    """The messages of one server-to-client websocket frame."""
    inner_bytes = int.from_bytes(raw[:8], "little")
    compressed_bytes = int.from_bytes(raw[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(
        raw[16 : 16 + compressed_bytes], max_output_size=inner_bytes
    )
    return list(msgspec.msgpack.decode(inner)["messages"])


@dataclass
class Attempt:
    """What a client got: the refusal status (None: connected) and the messages it received."""

    status: int | None = None
    refusal: str = ""
    messages: list[dict] = field(default_factory=list)
    sent_update: bool = False


def _send(connection: ClientConnection, message: _messages.Message) -> None:
    connection.send(msgspec.msgpack.encode(message.as_serializable_dict()))


def _camera() -> _messages.ViewerCameraMessage:
    return _messages.ViewerCameraMessage(
        wxyz=(1.0, 0.0, 0.0, 0.0),
        position=(0.3, -0.85, 0.45),
        fov=1.0,
        near=0.01,
        far=100.0,
        image_height=480,
        image_width=640,
        look_at=(0.3, 0.0, 0.05),
        up_direction=(0.0, 0.0, 1.0),
    )


def try_to_set(
    url: str,
    label: str,
    value: float,
    origin: str | None = None,
    headers: dict[str, str] | None = None,
    listen_s: float = 5.0,
) -> Attempt:
    """Connect, wait for the GUI element called ``label`` and set it to ``value``."""
    attempt = Attempt()
    try:
        connection = connect(
            url,
            origin=origin,  # type: ignore[arg-type]
            subprotocols=[SUBPROTOCOL],  # type: ignore[list-item]
            additional_headers=headers,
            open_timeout=10,
            # Read every frame as it comes: with a bounded queue the scene's stream fills it, the
            # server's close frame is never read, and each close waits out its 10 s timeout.
            max_queue=None,
        )
    except InvalidStatus as exc:
        attempt.status = exc.response.status_code
        attempt.refusal = bytes(exc.response.body).decode()
        return attempt
    with connection:
        deadline = time.monotonic() + listen_s
        uuid = None
        while uuid is None and time.monotonic() < deadline:
            try:
                raw = connection.recv(timeout=max(0.05, deadline - time.monotonic()))
            except TimeoutError:
                break
            for message in decode_frame(raw):  # type: ignore[arg-type]
                attempt.messages.append(message)
                if message.get("props", {}).get("label") == label:
                    uuid = message["uuid"]
        if uuid is not None:
            _send(connection, _camera())
            _send(connection, _messages.GuiUpdateMessage(uuid, {"value": value}))
            attempt.sent_update = True
            time.sleep(0.3)  # let the server read it before the connection closes
    return attempt


def environment_maps(url: str) -> list[dict]:
    """The environment map messages a new page at ``url`` (``ws://``) gets in its first 3 s
    (the label is none of the designer's, so the client listens all that time)."""
    attempt = try_to_set(url, "no such label", 0.0, listen_s=3.0)
    assert any(m.get("type") == "GuiSliderMessage" for m in attempt.messages)  # it listened
    return [m for m in attempt.messages if m.get("type") == "EnvironmentMapMessage"]


def visual_count(urdf_path: Path) -> int:
    """How many meshes ViserUrdf draws for a URDF: one per ``<visual>``."""
    return len(ET.parse(urdf_path).getroot().findall("link/visual"))


def _is_urdf_mesh(name: str, root: str) -> bool:
    """A mesh ViserUrdf drew under ``root``; the designer's red copy of one ends _infeasible."""
    return name.startswith(f"{root}/") and not name.endswith("_infeasible")


class SceneWatcher:
    """In a background thread, a client that connects to ``ws://host:port`` (retrying until the
    server is up), as a browser tab opened at the page would, and records
    ``(time.perf_counter(), name)`` for every mesh message it receives: the robot arriving."""

    MESH_MESSAGES = frozenset({"GlbMessage", "MeshMessage"})

    def __init__(self, port: int, host: str = "127.0.0.1") -> None:
        self.url = f"ws://{host}:{port}"
        self.meshes: list[tuple[float, str]] = []
        self.connected_at: float | None = None
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="scene-watcher", daemon=True)
        self._thread.start()

    def mesh_names(self, root: str) -> list[str]:
        """The URDF meshes received under ``root`` (not the designer's red copies of them)."""
        return [name for _, name in list(self.meshes) if _is_urdf_mesh(name, root)]

    def time_of_mesh(self, root: str, count: int) -> float | None:
        """When the ``count``-th URDF mesh under ``root`` arrived, or None if it has not yet."""
        times = [at for at, name in list(self.meshes) if _is_urdf_mesh(name, root)]
        return times[count - 1] if len(times) >= count else None

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)

    def _run(self) -> None:
        try:
            self._watch()
        except BaseException as exc:  # reported to the test through .error
            self.error = exc

    def _watch(self) -> None:
        while not self._stop.is_set():
            try:
                connection = connect(
                    self.url,
                    subprotocols=[SUBPROTOCOL],  # type: ignore[list-item]
                    open_timeout=2,
                    max_queue=None,  # as in try_to_set: the close frame is read at once
                )
            except OSError:
                time.sleep(0.005)
                continue
            break
        else:
            return
        self.connected_at = time.perf_counter()
        with connection:
            while not self._stop.is_set():
                try:
                    raw = connection.recv(timeout=0.2)
                except TimeoutError:
                    continue
                except ConnectionClosed:
                    return
                now = time.perf_counter()
                for message in decode_frame(raw):  # type: ignore[arg-type]
                    if message.get("type") in self.MESH_MESSAGES:
                        self.meshes.append((now, str(message.get("name", ""))))
