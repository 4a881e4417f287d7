"""The FastAPI application: routers, the landing page, and the request guards.

A malformed request gets a 422 whose ``detail`` is one line naming each field, as every other
error's is, with pydantic's list of the errors under ``errors``.

Guards, before any route runs: a ``Host`` that is not a name of this server gets a 421 and every
response carries the no-framing headers (``app.api.edge``, the rule in ``app.access.hosts``);
a body over ``max_body_bytes`` (declared or chunked; the URDF import takes up to
``max_import_bytes``) gets a 413; a change (POST, PUT, PATCH, DELETE) sent by a web page of
another site gets a 403, so a page open in the user's browser cannot drive the robot through a
loopback server (the ``Origin`` must be a name and the port of this server). Clients that are
not browsers send no ``Origin`` and are not affected. The emergency stop and relax
(``EMERGENCY_PATHS``) are exempt from the Origin rule, as they are from the token: they cannot
move a servo, so a stop from any page is harmless, and a stop must never be refused.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.middleware.base import RequestResponseEndpoint
from starlette.requests import ClientDisconnect

from app.access.hosts import HostPolicy
from app.api.deps import EMERGENCY_PATHS, ApiSettings
from app.api.edge import EdgeGuard, local_of
from app.api.request_body import check_body_handed_on, keep_body
from app.api.routers import calibration, drive, export, gait, robots, servo_link, tune
from app.model.robot import ASSETS_DIR
from app.runtime.session import Session

STATIC_DIR = (
    ASSETS_DIR.parent / "static"
    if (ASSETS_DIR.parent / "static").is_dir()
    else (Path(__file__).resolve().parents[1] / "_static")
)


SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
# A 422 for a malformed request: one line for the user, and pydantic's list for programs.
VALIDATION_ERROR: dict[str, Any] = {
    "title": "HTTPValidationError",
    "type": "object",
    "required": ["detail", "errors"],
    "properties": {
        "detail": {
            "type": "string",
            "title": "Detail",
            "description": "one line naming each field: `stride_m: Input should be greater than 0`",
        },
        "errors": {
            "type": "array",
            "title": "Errors",
            "items": {"$ref": "#/components/schemas/ValidationError"},
        },
    },
}


def json_safe(value: Any) -> Any:
    """``value`` with every NaN or infinity and every byte string as text: an error that echoes
    a bad input (``{"stride_m": Infinity}``, a body that is not UTF-8) must still be sent."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, (bytes, bytearray)):
        return bytes(value).decode("utf-8", errors="replace")
    if isinstance(value, dict):
        return {key: json_safe(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(item) for item in value]
    return value


async def guard_request(
    request: Request, call_next: RequestResponseEndpoint, settings: ApiSettings, hosts: HostPolicy
) -> Response:
    """The Origin and body guards of the module docstring, before ``call_next`` runs the route."""
    if request.method not in SAFE_METHODS and request.url.path not in EMERGENCY_PATHS:
        refusal = hosts.origin_refusal(request.headers.get("origin"), local_of(request.scope))
        if refusal is not None:
            return JSONResponse({"detail": refusal}, status_code=403)
    limit = settings.body_limit(request.url.path)
    declared = request.headers.get("content-length")
    if declared is not None and (
        not (declared.isascii() and declared.isdigit()) or int(declared) > limit
    ):
        return JSONResponse({"detail": f"request body over {limit} bytes"}, status_code=413)
    if request.method not in SAFE_METHODS and declared is None:
        body = b""
        try:
            async for chunk in request.stream():
                body += chunk
                if len(body) > limit:
                    return JSONResponse(
                        {"detail": f"request body over {limit} bytes"}, status_code=413
                    )
        except ClientDisconnect:  # nobody is left to answer
            return Response(status_code=400)
        keep_body(request, body)  # the route reads the body this guard read
    return await call_next(request)


def create_app(session: Session, settings: ApiSettings | None = None) -> FastAPI:
    settings = settings or ApiSettings()
    check_body_handed_on()  # the chunked-body guard needs it: fails loudly on another Starlette
    app = FastAPI(
        title="Trotter API",
        version="0.1.0",
        description="Drive the Trotter gait designer: gait parameters, plans, the servo link.",
    )
    hosts = HostPolicy.for_bind(settings.host)
    app.state.session = session
    app.state.settings = settings
    app.state.hosts = hosts

    @app.exception_handler(RequestValidationError)
    async def validation_error(_request: Request, exc: RequestValidationError) -> JSONResponse:
        errors = jsonable_encoder(json_safe(exc.errors()))
        return JSONResponse({"detail": drive.one_line(errors), "errors": errors}, 422)

    fastapi_openapi = app.openapi

    def openapi() -> dict[str, Any]:
        """FastAPI's document, its 422 schema the one ``validation_error`` sends."""
        if app.openapi_schema is None:
            fastapi_openapi()["components"]["schemas"]["HTTPValidationError"] = VALIDATION_ERROR
        return app.openapi_schema or fastapi_openapi()

    app.openapi = openapi  # type: ignore[method-assign]  # FastAPI's documented way to change it

    @app.middleware("http")
    async def guard_requests(request: Request, call_next: RequestResponseEndpoint) -> Response:
        return await guard_request(request, call_next, settings, hosts)

    app.add_middleware(EdgeGuard, policy=hosts)  # added last: it runs first

    @app.get("/api/health", tags=["health"], summary="Liveness and versions")
    def health() -> dict:
        return {
            "status": "ok",
            "robot": session.robot.name,
            "session_version": session.version,
            "designer_port": settings.designer_port,
        }

    routers = (
        gait.router,
        servo_link.router,
        servo_link.legacy_router,
        robots.router,
        calibration.router,
        export.router,
    )
    for router in (*routers, tune.router, drive.router):
        app.include_router(router)

    @app.get("/", include_in_schema=False)
    def landing() -> FileResponse:
        return FileResponse(STATIC_DIR / "index.html")

    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")
    return app
