"""Settings of one physics check run (SI units), validated like ``app.planning.gait.GaitParams``.

Besides how the run is played, the settings can perturb the world the plan runs in, so a gait
can be checked against model error (the tuner, ``app.tuning``, runs each candidate in several
such worlds): the links' masses, a payload on the body, the centre of mass moved, a weaker or
slower servo, and the command reaching the servos late. The defaults perturb nothing, and then
the run is exactly the unperturbed one, bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from app.model.geometry import ServoSpec
from app.physics.playback import Interpolation


@dataclass(frozen=True)
class MassDistribution:
    """Model error in the masses, applied by ``app.physics.model``; the default is the URDF's."""

    mass_scale: float = 1.0  # every link's mass and inertia times this
    payload_kg: float = 0.0  # extra mass on the base link, spread like it
    com_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # whole-robot CoM shift, body frame

    @property
    def is_nominal(self) -> bool:
        return self.mass_scale == 1.0 and self.payload_kg == 0.0 and not any(self.com_offset_m)


# The centre of mass may move at most this far along each axis (m).
MAX_COM_OFFSET_M = 0.05
# The fields that perturb the world (the rest say how the run is played and measured).
PERTURBATION_FIELDS: tuple[str, ...] = (
    "friction",
    "mass_scale",
    "payload_kg",
    "com_offset_m",
    "stall_torque_scale",
    "servo_speed_scale",
    "command_latency_s",
)

_TICK_TOLERANCE = 1e-9


def _is_multiple(value: float, unit: float) -> bool:
    ratio = value / unit
    return abs(ratio - round(ratio)) < _TICK_TOLERANCE * max(1.0, ratio) and round(ratio) >= 1


class SimulationSettings(BaseModel):
    """How the planned trot is run in MuJoCo. Defaults: the SSC-32 playing the keyframes."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    cycles: int = Field(4, ge=1, le=200, description="Gait cycles to run after settling")
    interpolation: Interpolation = Field(
        "linear", description="linear: SSC-32 moves over T/N; step: jump at each keyframe"
    )
    friction: float = Field(0.8, gt=0.0, le=5.0, description="Foot-ground friction coefficient")
    settle_s: float = Field(
        1.0, ge=0.0, le=10.0, description="Time standing in the first keyframe's pose (s)"
    )
    timestep_s: float = Field(0.001, gt=0.0, le=0.005, description="Physics time step (s)")
    sample_interval_s: float = Field(
        0.005, gt=0.0, le=0.1, description="Time between recorded samples (s)"
    )
    servo_update_s: float = Field(
        0.02, gt=0.0, le=0.1, description="Servo pulse frame: the command reaches it this often (s)"
    )
    fall_tilt_rad: float = Field(
        math.pi / 4, gt=0.0, le=math.pi / 2, description="Roll or pitch beyond this is a fall (rad)"
    )

    mass_scale: float = Field(
        1.0, ge=0.5, le=2.0, description="Every link's mass and inertia times this (model error)"
    )
    payload_kg: float = Field(
        0.0, ge=0.0, le=10.0, description="Extra mass carried by the body, spread like it (kg)"
    )
    com_offset_m: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0),
        description="The whole robot's centre of mass moved by this, in the body frame (m)",
    )
    stall_torque_scale: float = Field(
        1.0, ge=0.1, le=2.0, description="Servo stall torque times this (a weak battery or servo)"
    )
    servo_speed_scale: float = Field(
        1.0, ge=0.1, le=2.0, description="Servo top speed times this (a weak battery or servo)"
    )
    command_latency_s: float = Field(
        0.0, ge=0.0, le=0.2, description="The servos get each command this late (s)"
    )

    @field_validator("com_offset_m")
    @classmethod
    def _small_offset(cls, value: tuple[float, float, float]) -> tuple[float, float, float]:
        if not all(abs(v) <= MAX_COM_OFFSET_M for v in value):
            raise ValueError(f"each centre-of-mass offset must be within ±{MAX_COM_OFFSET_M} m")
        return value

    @model_validator(mode="after")
    def _whole_ticks(self) -> SimulationSettings:
        if not _is_multiple(self.sample_interval_s, self.timestep_s):
            raise ValueError("sample_interval_s must be a whole number of time steps")
        if not _is_multiple(self.servo_update_s, self.sample_interval_s):
            raise ValueError("servo_update_s must be a whole number of sample intervals")
        return self

    @property
    def steps_per_sample(self) -> int:
        return round(self.sample_interval_s / self.timestep_s)

    @property
    def samples_per_update(self) -> int:
        return round(self.servo_update_s / self.sample_interval_s)

    @property
    def settle_steps(self) -> int:
        return round(self.settle_s / self.timestep_s)

    @property
    def mass_distribution(self) -> MassDistribution:
        """How the model builder changes the URDF's masses (``app.physics.model``)."""
        return MassDistribution(
            mass_scale=self.mass_scale, payload_kg=self.payload_kg, com_offset_m=self.com_offset_m
        )

    def world_servo(self, servo: ServoSpec) -> ServoSpec:
        """``servo`` as this world has it: stall torque and top speed scaled.

        The position loop's gain scales with the stall torque (same full-torque error band) and
        the back-EMF damping with stall torque over top speed, as for a motor on a weaker supply.
        The unperturbed servo is returned as it is.
        """
        torque, speed = self.stall_torque_scale, self.servo_speed_scale
        if torque == 1.0 and speed == 1.0:
            return servo
        damping = servo.damping_nm_s_per_rad
        return dataclasses.replace(
            servo,
            stall_torque_nm=servo.stall_torque_nm * torque,
            seconds_per_60deg=servo.seconds_per_60deg / speed,
            damping_nm_s_per_rad=None if damping is None else damping * torque / speed,
        )

    def perturbation(self) -> dict[str, object]:
        """The world fields of these settings (JSON-ready)."""
        data = self.model_dump(mode="json")
        return {name: data[name] for name in PERTURBATION_FIELDS}
