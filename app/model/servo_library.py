"""The servo library (``assets/servos.json``): hobby servos a robot can be built with.

Each entry gives the datasheet speed (s/60° at a stated voltage), stall torque (N·m and the
kgf·cm figure it comes from), travel, mass and pulse range, with its source; the fields in
``estimated`` are not datasheet figures. ``servo_spec`` turns an entry into the ``ServoSpec``
that ``robot.json`` and the physics check use.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Literal

from app.core.errors import UserError
from app.model.geometry import ServoSpec
from app.model.robot import ASSETS_DIR

SERVO_LIBRARY_PATH = ASSETS_DIR / "servos.json"
SERVO_LIBRARY_FORMAT = "trotter-servo-library/1"
KGF_CM_TO_NM = 0.0980665
DEFAULT_SERVO = "DS3218MG"


class ServoLibraryError(UserError, ValueError):
    """An unknown servo, or a library file that is not valid; one line."""


@dataclass(frozen=True)
class ServoModel:
    """One library entry; torques in N·m, speed in s/60°, travel in degrees, mass in grams."""

    key: str
    name: str
    source: str
    protocol: Literal["pwm", "lx16a"]
    voltage_v: float
    seconds_per_60deg: float
    stall_torque_kgf_cm: float
    stall_torque_nm: float
    travel_deg: float
    mass_g: float
    size_mm: tuple[float, float, float]
    pulse_min_us: float
    pulse_max_us: float
    full_torque_error_deg: float
    armature_kg_m2: float
    estimated: tuple[str, ...] = field(default_factory=tuple)

    @property
    def travel_rad(self) -> float:
        return math.radians(self.travel_deg)

    @property
    def us_per_rad(self) -> float:
        """Pulse change per radian: the pulse range spread over the travel."""
        return (self.pulse_max_us - self.pulse_min_us) / self.travel_rad

    @property
    def top_speed_rad_s(self) -> float:
        return math.pi / 3.0 / self.seconds_per_60deg

    def spec(self) -> ServoSpec:
        return ServoSpec(
            name=self.name,
            seconds_per_60deg=self.seconds_per_60deg,
            stall_torque_nm=self.stall_torque_nm,
            full_torque_error_deg=self.full_torque_error_deg,
            armature_kg_m2=self.armature_kg_m2,
            source=self.source,
        )

    def robot_json(self) -> dict:
        """The ``servo`` section of a robot folder's ``robot.json``."""
        return {
            "name": self.name,
            "source": self.source,
            "seconds_per_60deg": self.seconds_per_60deg,
            "stall_torque_nm": self.stall_torque_nm,
            "full_torque_error_deg": self.full_torque_error_deg,
            "armature_kg_m2": self.armature_kg_m2,
        }

    def to_dict(self) -> dict:
        return {
            "key": self.key,
            "name": self.name,
            "source": self.source,
            "protocol": self.protocol,
            "voltage_v": self.voltage_v,
            "seconds_per_60deg": self.seconds_per_60deg,
            "stall_torque_kgf_cm": self.stall_torque_kgf_cm,
            "stall_torque_nm": self.stall_torque_nm,
            "travel_deg": self.travel_deg,
            "mass_g": self.mass_g,
            "size_mm": list(self.size_mm),
            "pulse_min_us": self.pulse_min_us,
            "pulse_max_us": self.pulse_max_us,
            "full_torque_error_deg": self.full_torque_error_deg,
            "armature_kg_m2": self.armature_kg_m2,
            "estimated": list(self.estimated),
        }


_NUMBERS = (
    "voltage_v",
    "seconds_per_60deg",
    "stall_torque_kgf_cm",
    "stall_torque_nm",
    "travel_deg",
    "mass_g",
    "pulse_min_us",
    "pulse_max_us",
    "full_torque_error_deg",
    "armature_kg_m2",
)
_FIELDS = frozenset({"name", "source", "protocol", "size_mm", "estimated", *_NUMBERS})
# What a servo file of the user's own may leave out, and what stands in for it (an estimate).
_FILE_DEFAULTS: dict[str, object] = {"protocol": "pwm", "full_torque_error_deg": 5.0}
_ESTIMATED_IN_FILES = ("size_mm", "full_torque_error_deg", "armature_kg_m2")
# The reference for armature estimates: the DS3218MG's, scaled by stall torque.
_ARMATURE_PER_NM = 0.0014 / 2.108


def _number(raw: dict, name: str, where: str) -> float:
    value = raw[name]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ServoLibraryError(f"{where}: {name} must be a number, not {value!r}")
    return float(value)


def _checked(key: str, raw: object, where: str, user_file: bool = False) -> ServoModel:
    """A servo entry, every field checked, one line naming the field when it is wrong.

    A library entry needs every field. A user's servo file (``user_file``) needs the datasheet
    figures (name, voltage, speed, stall torque in N·m or kgf·cm, travel, mass, pulse range);
    the protocol defaults to pwm, and size, full-torque error and armature are estimated.
    """
    if not isinstance(raw, dict):
        raise ServoLibraryError(f"{where}: a servo must be a JSON object of its figures")
    unknown = sorted(set(raw) - _FIELDS - ({"key"} if user_file else set()))
    if unknown:
        raise ServoLibraryError(
            f"{where}: unknown field {unknown[0]!r} (fields: {', '.join(sorted(_FIELDS))})"
        )
    raw = dict(raw)
    estimated = raw.get("estimated", [])
    if not isinstance(estimated, list) or not all(isinstance(v, str) for v in estimated):
        raise ServoLibraryError(f"{where}: estimated must be a list of field names")
    estimated = list(estimated)
    if user_file:
        for name in _ESTIMATED_IN_FILES:
            if name not in raw and name not in estimated:
                estimated.append(name)
        for name, value in _FILE_DEFAULTS.items():
            raw.setdefault(name, value)
        raw.setdefault("source", f"{where}: your own figures")
        nm, kgf = raw.get("stall_torque_nm"), raw.get("stall_torque_kgf_cm")
        if isinstance(nm, (int, float)) and kgf is None:
            raw["stall_torque_kgf_cm"] = nm / KGF_CM_TO_NM
        elif isinstance(kgf, (int, float)) and nm is None:
            raw["stall_torque_nm"] = kgf * KGF_CM_TO_NM
        raw.setdefault("size_mm", [0.0, 0.0, 0.0])
    missing = [name for name in ("name", "source", "protocol", "size_mm", *_NUMBERS) if
               name not in raw and not (user_file and name == "armature_kg_m2")]  # fmt: skip
    if missing:
        also = " (or stall_torque_nm)" if missing[0] == "stall_torque_kgf_cm" and user_file else ""
        raise ServoLibraryError(f"{where}: missing field {missing[0]!r}{also}")
    numbers = {name: _number(raw, name, where) for name in _NUMBERS if name in raw}
    if "armature_kg_m2" not in numbers:
        numbers["armature_kg_m2"] = numbers["stall_torque_nm"] * _ARMATURE_PER_NM
    for name in ("name", "source"):
        if not isinstance(raw[name], str) or not raw[name].strip():
            raise ServoLibraryError(f"{where}: {name} must be a non-empty text")
    if raw["protocol"] not in ("pwm", "lx16a"):
        raise ServoLibraryError(f"{where}: protocol must be pwm or lx16a, not {raw['protocol']!r}")
    size = raw["size_mm"]
    if (
        not isinstance(size, list)
        or len(size) != 3
        or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            for v in size
        )
    ):
        raise ServoLibraryError(f"{where}: size_mm must be three numbers (mm)")
    positive = ("voltage_v", "seconds_per_60deg", "stall_torque_nm", "travel_deg", "mass_g",
                "full_torque_error_deg")  # fmt: skip
    for name in positive:
        if not numbers[name] > 0:
            raise ServoLibraryError(f"{where}: {name} must be positive, not {numbers[name]:g}")
    if numbers["armature_kg_m2"] < 0:
        raise ServoLibraryError(f"{where}: armature_kg_m2 must not be negative")
    if numbers["travel_deg"] > 360:
        raise ServoLibraryError(
            f"{where}: travel_deg {numbers['travel_deg']:g} is more than a full turn"
        )
    agree = numbers["stall_torque_kgf_cm"] * KGF_CM_TO_NM
    if abs(agree - numbers["stall_torque_nm"]) > 5e-3 * max(agree, numbers["stall_torque_nm"]):
        raise ServoLibraryError(
            f"{where}: stall_torque_nm {numbers['stall_torque_nm']:g} is not stall_torque_kgf_cm "
            f"{numbers['stall_torque_kgf_cm']:g} x {KGF_CM_TO_NM}"
        )
    if not 0 < numbers["pulse_min_us"] < numbers["pulse_max_us"]:
        raise ServoLibraryError(
            f"{where}: pulse range {numbers['pulse_min_us']:g}-{numbers['pulse_max_us']:g} µs "
            "must be increasing and positive"
        )
    return ServoModel(
        key=key,
        name=raw["name"].strip(),
        source=raw["source"].strip(),
        protocol=raw["protocol"],
        size_mm=(float(size[0]), float(size[1]), float(size[2])),
        estimated=tuple(estimated),
        **numbers,
    )


@cache
def servo_library() -> dict[str, ServoModel]:
    """Every servo of ``assets/servos.json``, keyed by model (``DS3218MG`` …)."""
    document = json.loads(SERVO_LIBRARY_PATH.read_text(encoding="utf-8"))
    if document.get("format") != SERVO_LIBRARY_FORMAT:
        raise ServoLibraryError(f"servos.json: format must be {SERVO_LIBRARY_FORMAT!r}")
    return {
        key: _checked(key, raw, f"servos.json: servo {key}")
        for key, raw in document["servos"].items()
    }


def _plain(key: str) -> str:
    return "".join(c for c in key.lower() if c.isalnum())


def servo_model(key: str) -> ServoModel:
    """The library entry for ``key`` (case, spaces and dashes aside: ``es08ma ii``), or a
    one-line error listing them."""
    library = servo_library()
    for name, model in library.items():
        if _plain(name) == _plain(key):
            return model
    raise ServoLibraryError(f"unknown servo {key!r}; known servos: {', '.join(library)}")


def looks_like_servo_file(spec: str) -> bool:
    """Whether ``--servo`` names a file (a ``.json`` name or a path) rather than a model."""
    text = spec.strip()
    return text.lower().endswith(".json") or "/" in text or "\\" in text


def load_servo_file(path: Path) -> ServoModel:
    """A servo of the user's own: a JSON object with the fields of a ``servos.json`` entry
    (see ``_checked`` for which may be left out); errors are one line naming the file."""
    where = path.name
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = getattr(exc, "strerror", None) or exc
        raise ServoLibraryError(f"servo file {where}: cannot read it ({reason})") from None
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ServoLibraryError(
            f"servo file {where}: not valid JSON (line {exc.lineno}: {exc.msg})"
        ) from None
    key = raw.get("key", path.stem) if isinstance(raw, dict) else path.stem
    if not isinstance(key, str) or not key.strip():
        raise ServoLibraryError(f"servo file {where}: key must be a non-empty text")
    return _checked(key.strip(), raw, f"servo file {where}", user_file=True)


def resolve_servo(spec: str) -> ServoModel:
    """What ``--servo`` takes: a library model name, or a servo file of the user's own."""
    if looks_like_servo_file(spec):
        return load_servo_file(Path(spec).expanduser())
    return servo_model(spec)
