"""What a test does when something it needs is missing: skip on a developer's machine, fail in
CI (``CI`` set to true, as CI services and .ci/run set it), which installs everything."""

from __future__ import annotations

import os

import pytest


def in_ci() -> bool:
    return os.environ.get("CI", "").lower() in ("1", "true", "yes")


def skip_unless_ci(reason: str) -> None:
    if in_ci():
        pytest.fail(f"{reason}; CI must run this test (.ci/run installs it)", pytrace=False)
    pytest.skip(reason)
