"""What the physics check measures on a simulated run, against what the plan promised.

Definitions (world frame: origin at the body's ground projection when the gait starts, x along
the body's heading then, z up; the same frame as ``GaitPlan.body_world_m``):

- forward and lateral travel: along x and y for a command without a turn; with a yaw rate, the
  body's own displacement, each sample's step turned into the heading the body had then;
- mean forward speed: forward travel over the run's duration; planned speed: stride / period
  (4.2); lateral speed: lateral travel over the duration, against lateral stride / period;
- lateral drift: lateral travel at the end beyond the planned lateral travel (y at the end for
  the straight trot); yaw: heading change at the end (rad, unwrapped); yaw rate: the yaw
  change over the duration, against the commanded yaw rate;
- roll and pitch: body attitude against gravity (Z-Y-X Euler angles), RMS and maximum |value|;
- body height: height of the body frame's origin above the ground;
- fell: what a fall is, the body's attitude and height or the body itself touching down: roll
  or pitch beyond ``SimulationSettings.fall_tilt_rad`` (45° by default), the body frame's origin
  below ``FALL_HEIGHT_SHARE`` of the planned body height, or a geom of the body (the free body
  and the links welded to it) touching the ground. A leg link grazing the ground beside its own
  foot is not a fall (``RunRecord.leg_contact`` keeps when it happens);
- foot slip per step: one step is one planned support phase of one foot (phase < β); its slip
  is the net horizontal travel, while touching, of the material point of the foot that touches
  the ground (rolling of the sphere foot is not slip);
- swing touch share: share of the planned swing time in which the foot touches the ground
  anyway (the body tipped onto it, or the foot drags); touchdowns: unbroken contacts counted;
- joint torque: servo output torque = drive (actuator) torque + back-EMF damping torque; its peak
  |value| per joint against the stall torque, and the share of samples with a saturated drive.
"""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass

import numpy as np

from app.model.geometry import JOINTS, LEGS

# The body frame's origin below this share of the planned body height is a fall.
FALL_HEIGHT_SHARE = 0.5


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (..., 4) quaternions in (w, x, y, z) order."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=float), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=float), -1, 0)
    return np.stack(
        (
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ),
        axis=-1,
    )


def roll_pitch_yaw(quat_wxyz: np.ndarray) -> np.ndarray:
    """(..., 3) Z-Y-X Euler angles (roll about x, pitch about y, yaw about z) in rad."""
    w, x, y, z = np.moveaxis(np.asarray(quat_wxyz, dtype=float), -1, 0)
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.stack((roll, pitch, yaw), axis=-1)


def yaw_quaternion(yaw_rad: float) -> np.ndarray:
    return np.array([np.cos(yaw_rad / 2.0), 0.0, 0.0, np.sin(yaw_rad / 2.0)])


def contact_runs(contact: np.ndarray) -> list[tuple[int, int, int]]:
    """Unbroken contacts as (leg, first sample, last sample + 1) from a (samples, 4) bool array."""
    runs: list[tuple[int, int, int]] = []
    padded = np.zeros((contact.shape[0] + 2, contact.shape[1]), dtype=np.int8)
    padded[1:-1] = contact
    edges = np.diff(padded, axis=0)
    for leg in range(contact.shape[1]):
        starts = np.flatnonzero(edges[:, leg] == 1)
        stops = np.flatnonzero(edges[:, leg] == -1)
        runs.extend((leg, int(a), int(b)) for a, b in zip(starts, stops, strict=True))
    runs.sort(key=lambda run: (run[1], run[0]))
    return runs


def contact_point_travel(
    centres_m: np.ndarray, rotations: np.ndarray, radius_m: np.ndarray, contact: np.ndarray
) -> np.ndarray:
    """(samples - 1, 4, 2) horizontal travel of each foot's touching material point per sample.

    ``centres_m`` (samples, 4, 3) and ``rotations`` (samples, 4, 3, 3) are the foot spheres'
    centres and orientations. The point touching at sample k is the sphere's lowest point; its
    position at sample k + 1 follows the sphere's rigid motion. Zero unless both samples touch.
    """
    down = np.zeros((centres_m.shape[1], 3))
    down[:, 2] = -radius_m
    # Lowest point at k, expressed in the foot frame, then carried to sample k + 1.
    local = np.einsum("skji,kj->ski", rotations[:-1], down)
    moved = centres_m[1:] + np.einsum("skij,skj->ski", rotations[1:], local)
    travel = (moved - (centres_m[:-1] + down))[..., :2]
    both = contact[:-1] & contact[1:]
    return np.where(both[..., None], travel, 0.0)


@dataclass(frozen=True)
class PhysicsMetrics:
    """The physics check's figures for one run (SI units; angles in rad)."""

    duration_s: float
    planned_speed_mps: float
    mean_forward_speed_mps: float
    speed_ratio: float | None  # simulated / planned; None for a zero planned speed
    cycle_speeds_mps: tuple[float, ...]  # mean forward speed in each gait cycle
    distance_m: float
    lateral_drift_m: float
    yaw_change_rad: float
    planned_lateral_speed_mps: float
    lateral_speed_mps: float
    planned_yaw_rate_rad_s: float
    yaw_rate_rad_s: float
    roll_rms_rad: float
    roll_max_rad: float
    pitch_rms_rad: float
    pitch_max_rad: float
    planned_body_height_m: float
    start_body_height_m: float
    min_body_height_m: float
    fell: bool
    fell_at_s: float | None
    fall_reason: str | None
    steps: int  # planned support phases (of any foot) inside the run
    touchdowns: int  # unbroken ground contacts of any foot
    swing_touch_share: float
    foot_slip_mean_m: float
    foot_slip_max_m: float
    foot_slip_mean_by_leg_m: tuple[float, ...]  # 4 values in LEGS order
    peak_torque_nm: tuple[tuple[float, ...], ...]  # (4, 3) in LEGS x JOINTS order
    peak_torque_max_nm: float
    peak_torque_joint: str
    stall_torque_nm: float
    torque_ratio: float  # peak torque / stall torque
    saturated_share: float  # share of joint samples whose drive is at the stall torque

    def to_dict(self) -> dict:
        data = asdict(self)
        data["cycle_speeds_mps"] = list(self.cycle_speeds_mps)
        data["foot_slip_mean_by_leg_m"] = dict(zip(LEGS, self.foot_slip_mean_by_leg_m, strict=True))
        data["peak_torque_nm"] = {
            f"{leg}_{joint}": self.peak_torque_nm[i][j]
            for i, leg in enumerate(LEGS)
            for j, joint in enumerate(JOINTS)
        }
        return data


@dataclass(frozen=True)
class RunRecord:
    """Raw samples of a run, already in the gait's world frame (see the module docstring)."""

    times_s: np.ndarray  # (S,)
    body_pos_m: np.ndarray  # (S, 3)
    body_quat_wxyz: np.ndarray  # (S, 4)
    joint_angles_rad: np.ndarray  # (S, 4, 3)
    commanded_rad: np.ndarray  # (S, 4, 3)
    joint_torque_nm: np.ndarray  # (S, 4, 3) servo output torque
    drive_torque_nm: np.ndarray  # (S, 4, 3) the position loop's (actuator's) share
    feet_m: np.ndarray  # (S, 4, 3) foot frame origins
    foot_centres_m: np.ndarray  # (S, 4, 3) foot sphere centres
    foot_rotations: np.ndarray  # (S, 4, 3, 3)
    foot_radius_m: np.ndarray  # (4,)
    foot_contact: np.ndarray  # (S, 4) bool
    planned_support: np.ndarray  # (S, 4) bool: the plan has this foot on the ground
    body_contact: np.ndarray  # (S,) bool: a geom of the body touches the ground
    leg_contact: np.ndarray  # (S,) bool: a leg geom other than a foot sphere touches it


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(values)))) if values.size else 0.0


def body_travel_m(
    times_s: np.ndarray, body_pos_m: np.ndarray, yaw_rad: np.ndarray, turning: bool
) -> np.ndarray:
    """(S, 2) forward and lateral travel of the body (see the module docstring)."""
    if not turning:
        return body_pos_m[:, :2]
    step = np.diff(body_pos_m[:, :2], axis=0)
    heading = 0.5 * (yaw_rad[1:] + yaw_rad[:-1])
    c, s = np.cos(heading), np.sin(heading)
    local = np.stack((c * step[:, 0] + s * step[:, 1], -s * step[:, 0] + c * step[:, 1]), axis=-1)
    return np.concatenate((np.zeros((1, 2)), np.cumsum(local, axis=0)))


def compute_metrics(
    record: RunRecord,
    *,
    planned_speed_mps: float,
    planned_lateral_speed_mps: float = 0.0,
    planned_yaw_rate_rad_s: float = 0.0,
    planned_body_height_m: float,
    period_s: float,
    cycles: int,
    stall_torque_nm: float,
    fall_tilt_rad: float,
) -> PhysicsMetrics:
    t = record.times_s
    duration = float(t[-1] - t[0])
    rpy = roll_pitch_yaw(record.body_quat_wxyz)
    yaw = np.unwrap(rpy[:, 2])
    travel_xy = body_travel_m(t, record.body_pos_m, yaw, planned_yaw_rate_rad_s != 0.0)
    x, y = travel_xy[:, 0], travel_xy[:, 1]
    lateral = float(y[-1] - y[0])
    yaw_change = float(yaw[-1] - yaw[0])
    mean_speed = float((x[-1] - x[0]) / duration) if duration > 0 else 0.0

    cycle_ends = np.searchsorted(t, t[0] + period_s * np.arange(cycles + 1) - 1e-9)
    cycle_ends = np.minimum(cycle_ends, t.size - 1)
    cycle_speeds = tuple(
        float((x[b] - x[a]) / (t[b] - t[a])) if t[b] > t[a] else 0.0
        for a, b in itertools.pairwise(cycle_ends)
    )

    tilted = (np.abs(rpy[:, 0]) > fall_tilt_rad) | (np.abs(rpy[:, 1]) > fall_tilt_rad)
    sunk = record.body_pos_m[:, 2] < FALL_HEIGHT_SHARE * planned_body_height_m
    fallen = tilted | sunk | record.body_contact
    fell = bool(fallen.any())
    fell_at = reason = None
    if fell:
        k = int(np.argmax(fallen))
        fell_at = float(t[k] - t[0])
        if record.body_contact[k]:
            reason = "the body touched the ground"
        elif sunk[k]:
            reason = f"the body sank below {FALL_HEIGHT_SHARE:.0%} of its planned height"
        elif abs(rpy[k, 0]) > fall_tilt_rad:
            reason = f"roll beyond {np.degrees(fall_tilt_rad):.0f}°"
        else:
            reason = f"pitch beyond {np.degrees(fall_tilt_rad):.0f}°"

    travel = contact_point_travel(
        record.foot_centres_m, record.foot_rotations, record.foot_radius_m, record.foot_contact
    )
    slips, slip_legs = [], []
    for leg, start, stop in contact_runs(record.planned_support):
        if stop - start < 2:
            continue  # a support phase only starting at the last sample
        net = travel[start : stop - 1, leg].sum(axis=0)
        slips.append(float(np.hypot(net[0], net[1])))
        slip_legs.append(leg)
    swing = ~record.planned_support
    swing_touch = float((record.foot_contact & swing).sum() / swing.sum()) if swing.any() else 0.0
    slip_of, leg_of = np.array(slips), np.array(slip_legs, dtype=int)
    by_leg = tuple(
        float(slip_of[leg_of == leg].mean()) if (leg_of == leg).any() else 0.0 for leg in range(4)
    )

    peak = np.abs(record.joint_torque_nm).max(axis=0)
    worst = np.unravel_index(int(np.argmax(peak)), peak.shape)
    saturated = np.abs(record.drive_torque_nm) >= stall_torque_nm * (1.0 - 1e-6)
    return PhysicsMetrics(
        duration_s=duration,
        planned_speed_mps=planned_speed_mps,
        mean_forward_speed_mps=mean_speed,
        speed_ratio=mean_speed / planned_speed_mps if planned_speed_mps != 0 else None,
        cycle_speeds_mps=cycle_speeds,
        distance_m=float(x[-1] - x[0]),
        lateral_drift_m=lateral - planned_lateral_speed_mps * duration,
        yaw_change_rad=yaw_change,
        planned_lateral_speed_mps=planned_lateral_speed_mps,
        lateral_speed_mps=lateral / duration if duration > 0 else 0.0,
        planned_yaw_rate_rad_s=planned_yaw_rate_rad_s,
        yaw_rate_rad_s=yaw_change / duration if duration > 0 else 0.0,
        roll_rms_rad=_rms(rpy[:, 0]),
        roll_max_rad=float(np.abs(rpy[:, 0]).max()),
        pitch_rms_rad=_rms(rpy[:, 1]),
        pitch_max_rad=float(np.abs(rpy[:, 1]).max()),
        planned_body_height_m=planned_body_height_m,
        start_body_height_m=float(record.body_pos_m[0, 2]),
        min_body_height_m=float(record.body_pos_m[:, 2].min()),
        fell=fell,
        fell_at_s=fell_at,
        fall_reason=reason,
        steps=len(slips),
        touchdowns=len(contact_runs(record.foot_contact)),
        swing_touch_share=swing_touch,
        foot_slip_mean_m=float(np.mean(slips)) if slips else 0.0,
        foot_slip_max_m=float(np.max(slips)) if slips else 0.0,
        foot_slip_mean_by_leg_m=by_leg,
        peak_torque_nm=tuple(tuple(float(v) for v in row) for row in peak),
        peak_torque_max_nm=float(peak[worst]),
        peak_torque_joint=f"{LEGS[worst[0]]}_{JOINTS[worst[1]]}",
        stall_torque_nm=stall_torque_nm,
        torque_ratio=float(peak[worst] / stall_torque_nm),
        saturated_share=float(saturated.mean()),
    )
