"""Reproducible installs: pyproject.toml pins every dependency, direct and transitive, to one
version (``[tool.uv] constraint-dependencies``, written by .ci/pin_versions.py), names no
package index, and what is installed here is what it pins."""

from __future__ import annotations

import sys
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

PYPROJECT = Path(__file__).resolve().parents[2] / "pyproject.toml"


def _pyproject() -> dict:
    return tomllib.loads(PYPROJECT.read_text(encoding="utf-8"))


def _pins() -> list[Requirement]:
    return [Requirement(line) for line in _pyproject()["tool"]["uv"]["constraint-dependencies"]]


def _applies(pin: Requirement) -> bool:
    return pin.marker is None or pin.marker.evaluate()


def test_every_pin_is_one_exact_version_from_no_named_index():
    pins = _pins()
    assert pins, "no pins"
    for pin in pins:
        (specifier,) = pin.specifier
        assert specifier.operator == "==" and "*" not in specifier.version, pin
        assert pin.url is None and not pin.extras, pin
    # One pin per package and environment.
    keys = [(canonicalize_name(pin.name), str(pin.marker)) for pin in pins]
    assert len(keys) == len(set(keys))
    text = PYPROJECT.read_text(encoding="utf-8")
    assert "://" not in text.split("[tool.uv]", 1)[1]


def test_every_installed_dependency_is_the_pinned_version():
    pinned = {canonicalize_name(pin.name): pin for pin in _pins() if _applies(pin)}
    assert "mujoco" in pinned and "playwright" in pinned
    wrong = []
    for name, pin in pinned.items():
        try:
            installed = metadata.version(name)
        except metadata.PackageNotFoundError:
            wrong.append(f"{name}: not installed, pinned {pin.specifier}")
            continue
        if not pin.specifier.contains(installed, prereleases=True):
            wrong.append(f"{name} {installed}, pinned {pin.specifier}")
    assert not wrong, "installed versions differ from pyproject.toml's pins (uv sync): " + (
        "; ".join(wrong)
    )


def test_every_installed_distribution_is_pinned():
    """A dependency that came in unpinned (a new one, not re-pinned) is named."""
    pinned = {canonicalize_name(pin.name) for pin in _pins()}
    installed = {canonicalize_name(dist.metadata["Name"]) for dist in metadata.distributions()}
    unpinned = installed - pinned - {"trotter"}
    assert not unpinned, f"installed but not pinned (python3 .ci/pin_versions.py): {unpinned}"
