"""Shared dependencies of the API routers: the session, the settings and the bearer-token
guard."""

from __future__ import annotations

import math
import secrets
from typing import Annotated

from fastapi import Depends, HTTPException, Request, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from pydantic import BaseModel
from starlette.requests import HTTPConnection

# The settings and the remote-hardware rule live without FastAPI in app.access.settings.
from app.access.settings import (  # noqa: F401 - re-exported
    IMPORT_PATH,
    ApiSettings,
    remote_hardware_refusal,
)
from app.runtime.session import Session


class ErrorDetail(BaseModel):
    """An error: ``detail`` is one line for the user."""

    detail: str


def error(description: str) -> dict:
    return {"model": ErrorDetail, "description": description}


# What an emergency stop (POST, open to everyone) may get before its route runs.
OPEN_RESPONSES: dict[int | str, dict] = {
    400: error("The body is not text FastAPI can parse (e.g. not UTF-8)"),
    413: error("The request body is over the size limit"),
    421: error("The Host header is not a name of this server (app.access.hosts)"),
}
# What any other change (POST, PUT) may get before its route runs; merged into its responses.
CHANGE_RESPONSES: dict[int | str, dict] = {
    **OPEN_RESPONSES,
    401: error("This server needs 'Authorization: Bearer <token>' for changes (off loopback)"),
    403: error("Sent by a web page of another site"),
    429: error("Too many wrong tokens from this address: wait (Retry-After) and try again"),
}
# Changes that cannot move a servo, so that no token or Origin rule may ever refuse them.
EMERGENCY_PATHS = frozenset(
    {
        "/api/servo-link/stop",
        "/api/servo-link/relax",
        "/api/drive/stop",
        "/api/robot/stop",  # the servo link's first names, kept as aliases
        "/api/robot/relax",
    }
)


def get_session(request: Request) -> Session:
    return request.app.state.session


def get_settings(request: Request) -> ApiSettings:
    return request.app.state.settings


SessionDep = Annotated[Session, Depends(get_session)]
SettingsDep = Annotated[ApiSettings, Depends(get_settings)]
_bearer = HTTPBearer(auto_error=False)


def client_address(connection: HTTPConnection) -> str:
    """Where a request or a WebSocket comes from, as the wrong-token count keys it."""
    return connection.client.host if connection.client is not None else "an unknown address"


def require_token(
    request: Request,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
    settings: SettingsDep,
) -> None:
    """Mutating calls need ``Authorization: Bearer <token>`` when the server has a token; an
    address that offered too many wrong ones waits (``app.access.wrong_tokens``)."""
    if settings.token is None:
        return
    if credentials is not None:
        address = client_address(request)
        refusal = settings.wrong_tokens.refusal(address)
        if refusal is not None:
            wait = math.ceil(settings.wrong_tokens.wait_s(address))
            raise HTTPException(
                status_code=status.HTTP_429_TOO_MANY_REQUESTS,
                detail=refusal,
                headers={"Retry-After": str(max(1, wait))},
            )
        if secrets.compare_digest(credentials.credentials, settings.token):
            return
        settings.wrong_tokens.record(address)
    raise HTTPException(
        status_code=status.HTTP_401_UNAUTHORIZED,
        detail="this server needs 'Authorization: Bearer <token>' for changes",
        headers={"WWW-Authenticate": "Bearer"},
    )
