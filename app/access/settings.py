"""How the API and the designer were started (addresses, token, body limits, remote hardware,
network ports), and the remote-hardware rule both apply. Free of FastAPI, so the designer can
start before it loads. Loopback is decided in ``app.access.hosts``."""

from __future__ import annotations

import secrets
from dataclasses import dataclass, field
from typing import Any

from app.access.hosts import is_loopback
from app.access.wrong_tokens import WrongTokens

__all__ = ["IMPORT_PATH", "ApiSettings", "is_loopback", "remote_hardware_refusal"]
IMPORT_PATH = "/api/robots/import"


@dataclass
class ApiSettings:
    """How the API was started: where it listens and what it allows."""

    host: str = "127.0.0.1"
    port: int = 8000
    designer_port: int = 8080
    token: str | None = None  # required for mutating calls when set
    allow_remote_hardware: bool = False
    allow_network_ports: bool = False  # socket:// and rfc2217:// beyond loopback (app.access.ports)
    max_body_bytes: int = 64 * 1024
    max_import_bytes: int = 1024 * 1024  # POST /api/robots/import only: it carries URDF text
    # Shared by the API and the designer of one server: see app.access.wrong_tokens.
    wrong_tokens: WrongTokens = field(default_factory=WrongTokens, compare=False, repr=False)

    def body_limit(self, path: str) -> int:
        """The largest request body ``path`` takes (bytes)."""
        return self.max_import_bytes if path == IMPORT_PATH else self.max_body_bytes

    @staticmethod
    def for_host(host: str, token: str | None = None, **kwargs: Any) -> ApiSettings:
        """Loopback needs no token; any other address gets the given or a fresh one."""
        if token is None and not is_loopback(host):
            token = secrets.token_urlsafe(24)
        return ApiSettings(host=host, token=token, **kwargs)


def remote_hardware_refusal(settings: ApiSettings, kind: str) -> str | None:
    """Why connecting backend ``kind`` is refused on this server, or None if it is allowed.

    The built-in ``sim`` backend is always allowed. A real servo controller (any other kind)
    is allowed on a loopback server, or on any server started with ``--allow-remote-hardware``:
    otherwise anyone who can reach the address could move the robot.
    """
    if kind == "sim" or is_loopback(settings.host) or settings.allow_remote_hardware:
        return None
    return (
        f"connecting a real servo controller ({kind}) is off on a server listening on "
        f"{settings.host}: restart `trotter serve` with --allow-remote-hardware to allow it"
    )
