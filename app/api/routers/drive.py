"""Drive routes: live steering of the streaming robot (``app.runtime.drive_session``).

- ``GET /api/drive``: the drive status. ``PUT /api/drive`` sets the command
  ``{forward_mps, lateral_mps, yaw_rate_rad_s, gait}`` (and refreshes the 0.5 s dead-man).
- ``POST /api/drive/start``: stand, then walk the command on the connected servo controller (the
  simulated one by default). ``POST /api/drive/stop``: ramp down to a stand, then end the
  stream; like ``/api/servo-link/stop`` it is open to everyone (no token, any Origin).
- ``WS /api/drive/ws``: send the PUT body, or ``{"type": "start" | "stop" | "ping"}`` (a ping
  keeps the dead-man); receive the status after each message and at 10 Hz while driving, and
  ``{"type": "error", "detail": …}`` for a message that is refused.
- ``GET /drive``: the drive page (``static/drive.html``): keys, gamepad, sliders.

Token rules as for every change: off loopback a change needs ``Authorization: Bearer <token>``
and a page of another site is refused; the WebSocket takes the token as that header or, from a
browser, as the subprotocol ``bearer.<token>`` offered with ``trotter-drive`` (never in the
URL), one token per handshake, and always refuses a browser page of another site (``Origin``),
on loopback too.

Errors (``detail`` one line): 401/403 as above, 409 not connected, an upload streaming, or the
robot cannot stand or walk the gait (naming the frame, leg and joint), 422 a bad body.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import secrets
from typing import Any

from fastapi import APIRouter, Depends, Request, Response, WebSocket, WebSocketDisconnect, status
from fastapi.responses import HTMLResponse, JSONResponse
from pydantic import ValidationError

from app.access.hosts import HostPolicy
from app.access.settings import ApiSettings
from app.api.deps import (
    CHANGE_RESPONSES,
    OPEN_RESPONSES,
    SessionDep,
    client_address,
    error,
    require_token,
)
from app.api.edge import local_of
from app.api.routers.servo_link import REFUSED, refused_response
from app.planning.drive_planner import DriveCommand
from app.runtime.drive_session import DriveStatus
from app.runtime.session import Session
from app.servo.calibration import PlanRefusedError
from app.servo.streamer import StreamError

STATUS_PERIOD_S = 0.1
# A browser cannot set a WebSocket's headers: it offers the token as a subprotocol instead,
# ``new WebSocket(url, ["trotter-drive", "bearer." + token])`` (never in the URL).
DRIVE_PROTOCOL = "trotter-drive"
TOKEN_PROTOCOL_PREFIX = "bearer."
MAX_MESSAGE_CHARS = 4096
DRIVE_PAGE = "drive.html"
PLACEHOLDER_PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>Trotter: drive</title>
<meta name="viewport" content="width=device-width, initial-scale=1"></head>
<body><h1>Trotter: drive</h1>
<p>The drive page is not installed. Drive through <code>PUT /api/drive</code>,
<code>POST /api/drive/start</code> and <code>/stop</code>, or the WebSocket
<code>/api/drive/ws</code> (see <a href="/docs">the API</a>).</p></body></html>
"""


def _shown(name: str) -> str:
    return name if name.isidentifier() or name.isdigit() else json.dumps(name)[:80]


def one_line(errors: list[Any]) -> str:
    """Pydantic's errors as one line: ``forward_mps: Input should be …; gait: …``."""
    parts = []
    for item in errors:
        # A key that is no plain name (a newline, a space) is quoted, so the line stays one.
        loc = [_shown(str(part)) for part in item.get("loc", ()) if part != "body"]
        where = ".".join(loc) or "body"
        text = str(item.get("msg", "invalid")).splitlines()[0].removeprefix("Value error, ")
        parts.append(f"{where}: {text}")
    return "; ".join(parts)


router = APIRouter(tags=["drive"])
BAD_BODY: dict[int | str, dict] = {422: error("A bad body: one line naming each field")}


def _conflict(exc: StreamError | PlanRefusedError) -> Response:
    if isinstance(exc, PlanRefusedError):
        return refused_response(exc)
    return JSONResponse({"detail": str(exc).splitlines()[0]}, status.HTTP_409_CONFLICT)


@router.get("/api/drive", summary="The drive: command, ramped command, clipping, stand, pose")
def get_drive(session: SessionDep) -> DriveStatus:
    return session.drive.status()


@router.put(
    "/api/drive",
    summary="Set the drive command (m/s, rad/s, gait); refreshes the 0.5 s dead-man",
    description="Takes effect at the next keyframe, ramped by the acceleration limits; a "
    "command the legs cannot walk is clipped (`clipped` says why). Does not start driving.",
    dependencies=[Depends(require_token)],
    responses={**CHANGE_RESPONSES, **BAD_BODY},
)
def put_drive(command: DriveCommand, session: SessionDep) -> DriveStatus:
    return session.drive.set_command(command)


@router.post(
    "/api/drive/start",
    summary="Start driving: stand, then walk the command on the connected servo controller",
    dependencies=[Depends(require_token)],
    responses={**CHANGE_RESPONSES, **REFUSED},
    response_model=DriveStatus,
)
def start_drive(session: SessionDep) -> Any:
    try:
        return session.drive.start()
    except (StreamError, PlanRefusedError) as exc:
        return _conflict(exc)


@router.post(
    "/api/drive/stop",
    summary="Stop driving: ramp down to a stand with four feet down, then end the stream",
    description="Open to everyone, like `/api/servo-link/stop` (the emergency stop, which ends any "
    "stream at once).",
    responses=OPEN_RESPONSES,
)
def stop_drive(session: SessionDep) -> DriveStatus:
    return session.drive.stop()


@router.get("/drive", include_in_schema=False)
def drive_page(request: Request) -> Response:
    from app.api.app import STATIC_DIR

    page = STATIC_DIR / DRIVE_PAGE
    if page.is_file():
        return HTMLResponse(page.read_text(encoding="utf-8"))
    return HTMLResponse(PLACEHOLDER_PAGE)


# --- the WebSocket --------------------------------------------------------------------------------


def websocket_refusal(websocket: WebSocket, settings: ApiSettings) -> str | None:
    """Why this WebSocket may not drive: a page of another site, a missing token, or more than
    one token offered (each handshake gets one guess, as each request does)."""
    hosts: HostPolicy = websocket.app.state.hosts
    refusal = hosts.origin_refusal(websocket.headers.get("origin"), local_of(websocket.scope))
    if refusal is not None:
        return refusal
    if settings.token is None:
        return None
    header = websocket.headers.get("authorization", "")
    scheme, _, credentials = header.partition(" ")
    tokens = [credentials] if scheme.lower() == "bearer" else []
    tokens += [
        offered.removeprefix(TOKEN_PROTOCOL_PREFIX)
        for offered in websocket.scope.get("subprotocols", ())
        if offered.startswith(TOKEN_PROTOCOL_PREFIX)
    ]
    if len(tokens) > 1:
        return "offer one token: one Authorization header or one bearer.<token> subprotocol"
    address = client_address(websocket)
    if tokens:
        limited = settings.wrong_tokens.refusal(address)
        if limited is not None:
            return limited
        if secrets.compare_digest(tokens[0].encode(), settings.token.encode()):
            return None
        settings.wrong_tokens.record(address)
    return (
        "this server needs 'Authorization: Bearer <token>' or the subprotocol "
        f"'{TOKEN_PROTOCOL_PREFIX}<token>' to drive"
    )


def _handle(session: Session, text: str) -> dict[str, Any] | None:
    """Apply one client message; an error reply, or None when it was applied."""
    if len(text) > MAX_MESSAGE_CHARS:
        return {"type": "error", "detail": f"message over {MAX_MESSAGE_CHARS} characters"}
    try:
        message = json.loads(text)
    except ValueError:
        return {"type": "error", "detail": "not JSON: send the PUT /api/drive body or a type"}
    if not isinstance(message, dict):
        return {"type": "error", "detail": "send a JSON object"}
    kind = message.get("type", "command")
    drive = session.drive
    try:
        if kind == "ping":
            drive.touch()
        elif kind == "start":
            drive.start()
        elif kind == "stop":
            drive.stop()
        elif kind == "command":
            fields = {key: value for key, value in message.items() if key != "type"}
            drive.set_command(DriveCommand.model_validate(fields))
        else:
            return {"type": "error", "detail": f"unknown type {str(kind)[:40]!r}"}
    except ValidationError as exc:
        return {"type": "error", "detail": one_line(list(exc.errors()))}
    except (StreamError, PlanRefusedError) as exc:
        return {"type": "error", "detail": str(exc).splitlines()[0]}
    return None


@router.websocket("/api/drive/ws")
async def drive_socket(websocket: WebSocket) -> None:
    session: Session = websocket.app.state.session
    refusal = websocket_refusal(websocket, websocket.app.state.settings)
    if refusal is not None:
        await websocket.close(code=1008, reason=refusal[:120])
        return
    offered = websocket.scope.get("subprotocols", ())
    await websocket.accept(subprotocol=DRIVE_PROTOCOL if DRIVE_PROTOCOL in offered else None)
    sending = asyncio.Lock()

    async def send(payload: dict[str, Any]) -> None:
        async with sending:
            await websocket.send_json(payload)

    async def status_now() -> None:
        await send({"type": "status", **session.drive.status().model_dump(mode="json")})

    async def follow() -> None:
        while True:
            await asyncio.sleep(STATUS_PERIOD_S)
            if session.drive.active:
                await status_now()

    follower = asyncio.create_task(follow())
    try:
        await status_now()
        while True:
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                break
            text = message.get("text")
            reply = (
                {"type": "error", "detail": "send text frames of JSON"}
                if text is None
                else _handle(session, text)
            )
            if reply is not None:
                await send(reply)
            await status_now()
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        follower.cancel()
        with contextlib.suppress(asyncio.CancelledError, WebSocketDisconnect, RuntimeError):
            await follower
