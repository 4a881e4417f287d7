"""Is the servo strong enough? The static torque of the stand pose against the stall torque.

The stand pose is ``app.servo.poses.stand_pose``: every foot below its stance anchor at the
robot's stand height (its default gait's body height, ``app.planning.default_gait``; a robot that
cannot reach it: its own ``default_body_height_m``), the body level, all four feet down. The ground
pushes each foot straight up; together the four forces carry the whole weight M·g and balance it
about the centre of mass (``app.model.mass``'s mass model, the legs posed): Σf = M·g, Σf·x =
M·g·c_x and Σf·y = M·g·c_y. Four feet and three equations: the forces are the least-squares
(minimum-norm) solution, the share of a symmetric robot being M·g/4 per foot. Each joint then
holds

    τ = ∂V/∂q - Jᵀ·f,    V(q) = M·g·c_z(q)

J being the foot's Jacobian (``app.model.kinematics.forward_kinematics``) and V the potential energy
of the posed legs (their own weight pulls the other way), both by central differences. Past
``WARN_FRACTION`` of the stall torque a joint gets a warning: a servo near stall has no margin
left to move, and it heats up holding the robot still.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from app.model.geometry import JOINTS, LEGS, Robot
from app.model.kinematics import forward_kinematics
from app.model.mass import robot_mass_model
from app.model.servo_library import ServoModel, servo_library
from app.servo.poses import stand_pose

GRAVITY_M_S2 = 9.80665
WARN_FRACTION = 0.5
_STEP_RAD = 1e-6
JOINT_LABELS = {"hip": "hip roll", "shoulder": "shoulder pitch", "knee": "knee"}


@dataclass(frozen=True)
class StandLoad:
    """The stand pose's holding torque per joint, in LEGS x JOINTS order."""

    mass_kg: float
    angles_rad: np.ndarray  # (4, 3) the stand pose
    foot_force_n: np.ndarray  # (4,) the ground's push on each foot, up
    torque_nm: np.ndarray  # (4, 3) |τ| each joint holds

    @cached_property
    def worst_nm(self) -> float:
        return float(self.torque_nm.max())

    def by_joint(self) -> dict[str, tuple[str, float]]:
        """hip / shoulder / knee -> (the leg where it is largest, that torque in N·m)."""
        out = {}
        for j, role in enumerate(JOINTS):
            i = int(np.argmax(self.torque_nm[:, j]))
            out[role] = (LEGS[i], float(self.torque_nm[i, j]))
        return out


def _numeric_jacobian(f: Callable[[np.ndarray], np.ndarray], q: np.ndarray) -> np.ndarray:
    """(4, 3, ...) d f(q) / d q[leg, joint], central differences; f maps (n, 4, 3) -> (n, ...)."""
    steps = np.zeros((2, 4, 3, 4, 3))
    for i in range(4):
        for j in range(3):
            steps[0, i, j, i, j] = _STEP_RAD
            steps[1, i, j, i, j] = -_STEP_RAD
    values = f((q + steps).reshape(-1, 4, 3))
    values = values.reshape(2, 4, 3, *values.shape[1:])
    return (values[0] - values[1]) / (2 * _STEP_RAD)


def stand_load(robot: Robot) -> StandLoad:
    """The holding torques of ``robot``'s stand pose (see the module docstring).

    ``ValueError`` when the robot cannot stand (a leg out of reach)."""
    try:
        q = stand_pose(robot)
    except ValueError:  # the default gait's height out of reach: the robot's own stand height
        q = stand_pose(robot, body_height_m=robot.default_body_height_m)
    masses = robot_mass_model(robot)
    weight = masses.total_mass_kg * GRAVITY_M_S2
    feet = forward_kinematics(q, robot)
    com = masses.com_body_m(q)
    balance = np.vstack([np.ones(4), feet[:, 0], feet[:, 1]])
    wanted = weight * np.array([1.0, com[0], com[1]])
    force = np.linalg.lstsq(balance, wanted, rcond=None)[0]
    foot_jacobian = _numeric_jacobian(lambda a: forward_kinematics(a, robot), q)
    # d foot[k] / d q[i, j] is zero but for k == i; the push is along z.
    legs = np.arange(4)
    push_torque = foot_jacobian[legs, :, legs, 2] * force[:, None]
    potential = weight * _numeric_jacobian(lambda a: masses.com_body_m(a)[..., 2:3], q)[..., 0]
    torque = np.abs(potential - push_torque)
    return StandLoad(
        mass_kg=float(masses.total_mass_kg),
        angles_rad=q,
        foot_force_n=force,
        torque_nm=torque,
    )


@dataclass(frozen=True)
class ServoCheck:
    """A stand load against one servo: the fraction of stall per joint, and a suggestion."""

    load: StandLoad
    servo_name: str
    stall_torque_nm: float
    suggestion: ServoModel | None  # the weakest library servo that holds every joint ≤ 50 %
    strongest: ServoModel  # the library's strongest, for when none does

    @property
    def fraction(self) -> np.ndarray:
        return self.load.torque_nm / self.stall_torque_nm

    @property
    def ok(self) -> bool:
        return bool(self.fraction.max() <= WARN_FRACTION)

    def lines(self) -> list[str]:
        """The check as ``trotter robot import | new | show`` print it."""
        load = self.load
        lines = [
            f"  servo check (standing, {load.mass_kg:.3g} kg on four feet, "
            f"{self.servo_name.split(',')[0]} {self.stall_torque_nm:.3g} N·m stall):"
        ]
        for role, (leg, torque) in load.by_joint().items():
            share = torque / self.stall_torque_nm
            flag = "  <- past 50 %" if share > WARN_FRACTION else ""
            lines.append(
                f"    {JOINT_LABELS[role]}: {torque:.3g} N·m ({100 * share:.0f} % of stall, "
                f"{leg}){flag}"
            )
        warning = self.warning()
        if warning:
            lines.append(f"    warning: {warning}")
        return lines

    def warning(self) -> str | None:
        """One line when a joint is past ``WARN_FRACTION`` of stall, naming a servo that would
        do (or saying none does); None when every joint is within it."""
        if self.ok:
            return None
        worst = self.fraction.max()
        i, j = np.unravel_index(int(np.argmax(self.fraction)), self.fraction.shape)
        text = (
            f"the servos hold the stand pose at up to {100 * worst:.0f} % of their stall torque "
            f"({LEGS[i]} {JOINT_LABELS[JOINTS[j]]}, {self.load.torque_nm[i, j]:.3g} N·m); "
            f"past {100 * WARN_FRACTION:.0f} % they cannot walk it"
        )
        if self.suggestion is not None:
            share = self.load.worst_nm / self.suggestion.stall_torque_nm
            return (
                f"{text}: the {self.suggestion.key} ({self.suggestion.stall_torque_nm:.3g} N·m) "
                f"would hold it at {100 * share:.0f} % (--servo {self.suggestion.key})"
            )
        need = self.load.worst_nm / WARN_FRACTION
        return (
            f"{text}: no servo of the library does (it needs {need:.3g} N·m stall; the "
            f"strongest, the {self.strongest.key}, has {self.strongest.stall_torque_nm:.3g})"
        )

    def to_dict(self) -> dict:
        return {
            "mass_kg": self.load.mass_kg,
            "servo": self.servo_name,
            "stall_torque_nm": self.stall_torque_nm,
            "foot_force_n": [round(float(v), 6) for v in self.load.foot_force_n],
            "torque_nm": {
                f"{leg}_{role}": round(float(self.load.torque_nm[i, j]), 6)
                for i, leg in enumerate(LEGS)
                for j, role in enumerate(JOINTS)
            },
            "warn_fraction": WARN_FRACTION,
            "ok": self.ok,
            "suggestion": None if self.suggestion is None else self.suggestion.key,
            "warning": self.warning(),
        }


def weakest_servo_that_holds(torque_nm: float) -> ServoModel | None:
    """The library servo of least stall torque that holds ``torque_nm`` within 50 % of it."""
    able = [m for m in servo_library().values() if torque_nm <= WARN_FRACTION * m.stall_torque_nm]
    return min(able, key=lambda m: m.stall_torque_nm, default=None)


def check_servo(robot: Robot) -> ServoCheck:
    """The stand load of ``robot`` against its own servo (``robot.json``), with a suggestion
    kept at the robot's own mass (a lighter or heavier servo changes it a little)."""
    load = stand_load(robot)
    return ServoCheck(
        load=load,
        servo_name=robot.servo.name,
        stall_torque_nm=robot.servo.stall_torque_nm,
        suggestion=weakest_servo_that_holds(load.worst_nm),
        strongest=max(servo_library().values(), key=lambda m: m.stall_torque_nm),
    )
