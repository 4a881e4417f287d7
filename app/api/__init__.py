"""Trotter's REST API (FastAPI): routers per topic sharing the one ``Session`` through Depends.

``create_app`` is imported from ``app.api.app`` when first used: ``ApiSettings`` alone does not
load FastAPI (the designer needs only the settings).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from app.access.settings import ApiSettings

if TYPE_CHECKING:
    from app.api.app import create_app

__all__ = ["ApiSettings", "create_app"]


def __getattr__(name: str) -> object:
    if name == "create_app":
        from app.api.app import create_app

        return create_app
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
