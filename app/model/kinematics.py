"""Leg kinematics, vectorised over any number of targets: the general leg and the paper's.

**The general leg** (``app.model.robot.LegGeometry``): the joints' URDF angles q are their signs
times turns ψ about +x (hip) and about the pitch axis ñ (shoulder, knee). In the leg plane spanned
by x and up = ñ × x, write vectors as complex numbers x + i·up: a turn ψ about ñ multiplies by
e^(iψ). With K and F the thigh and the shank in that plane, (s_x, s_up) the shoulder offset and
ℓ the leg's constant offset along ñ, the FK is

    P  = K·e^(iψ2) + F·e^(i(ψ2 + ψ3))
    x  = hip_x + s_x + Re P
    z' = s_up + Im P                        the foot's height in the rolled leg plane
    Y  = e^(iψ1)·(z' + iℓ)                  the foot about the roll axis, in (up, ñ) coordinates

and the closed-form IK reads them backwards: |Y|² = z'² + ℓ² gives z' = ∓sqrt(|Y|² - ℓ²) (the
foot below the roll axis, or above it) and ψ1 = arg(Y·conj(z' + iℓ)); the law of cosines in the
leg plane gives cos(ψ3 + δ) = (|T|² - |K|² - |F|²) / (2|K||F|) for the target T from the shoulder
(δ the knee's bend at zero); and ψ2 = arg(T) - arg(K + F·e^(iψ3)). Each angle comes out of one
arctangent in the window [centre - π, centre + π] of its joint limits.

**The paper's leg** is the case K = -i·L2, F = -i·L3, s = (0, -L1), ℓ = 0: forward kinematics is
equations (1)-(4) of Li, Li, Rong and Meng (2011) and inverse kinematics equations (5)-(7),
written with ``atan2`` where the paper writes tan⁻¹ so every quadrant is right. With
R = L1 + L2·c2 + L3·c23 the FK of every leg reads

    px = ±b + L2·s2 + L3·s23
    py = ±(w + s1·R)            (+ for the left legs LF and LH)
    pz = -h - c1·R

A robot with the paper's layout (``Robot.paper``) is solved by the paper's equations directly
(the fast path); any other by the general closed form. Both solve the foot below the hip roll
axis first; a target that this leaves unsolved is tried once more with the foot above it, so a
foot above the roll axis gets its right angles or an honest status.

**Sphere feet.** Positions are the feet's contact points (``app.model.robot``): for a sphere foot
the sphere's centre, which the closed forms solve, less one radius straight down in the body frame.
The IK raises each target by the radius before solving, the FK lowers the centre by it, so the
sphere's lowest point lands on the target whatever the foot link's tilt. A point foot adds
nothing, and the built-in robot's numbers stay the paper's bit for bit.

Arrays are shaped ``(..., 4, 3)``: any leading shape, then the legs in ``LEGS`` order, then
(x, y, z) for positions or (hip, shoulder, knee) for angles. No Python loop runs per point.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from app.model.geometry import LEG_SIGN_Y, Robot

# A joint may sit this far beyond its URDF limit before it counts as a violation (rad): the
# plan is exact to float precision, so this only absorbs round-off.
LIMIT_TOLERANCE_RAD = 1e-9


class IKStatus(IntEnum):
    """Why a target was or was not solved."""

    OK = 0
    OUT_OF_REACH = 1
    INSIDE_INNER_LIMIT = 2
    JOINT_LIMIT = 3

    @property
    def label(self) -> str:
        return ik_status_text(self)


_STATUS_TEXT = {
    IKStatus.OK: "ok",
    IKStatus.OUT_OF_REACH: "out of reach",
    IKStatus.INSIDE_INNER_LIMIT: "too close to the hip (inside the inner limit)",
    IKStatus.JOINT_LIMIT: "beyond a joint limit",
}


def ik_status_text(status: int) -> str:
    """What an IK status says about a foot target, worded once for every message: "out of
    reach", "too close to the hip (inside the inner limit)", "beyond a joint limit" (or "ok")."""
    return _STATUS_TEXT[IKStatus(int(status))]


@dataclass(frozen=True)
class IKResult:
    """Joint angles for every target plus why each one is or is not feasible.

    ``angles_rad`` is always finite: a target beyond the leg's reach gets the angles that point
    the leg at it with the knee fully stretched or folded, and ``ok`` is False there.
    """

    angles_rad: np.ndarray  # (..., 4, 3)
    ok: np.ndarray  # (..., 4) bool
    status: np.ndarray  # (..., 4) int8 of IKStatus
    beyond_limit: np.ndarray  # (..., 4, 3) bool: which joint is outside its limits


def joint_signs(robot: Robot) -> np.ndarray:
    """(4, 3) the sign of each joint's URDF axis against +x (hip) and ñ (shoulder, knee)."""
    g = robot.legs
    return np.stack([g.hip_axis_sign, g.shoulder_axis_sign, g.knee_axis_sign], axis=-1)


def _general_forward(q: np.ndarray, robot: Robot) -> np.ndarray:
    g = robot.legs
    psi = q * joint_signs(robot)
    t1, t2 = psi[..., 0], psi[..., 1]
    t23 = t2 + psi[..., 2]
    c2, s2, c23, s23 = np.cos(t2), np.sin(t2), np.cos(t23), np.sin(t23)
    k, f, s = g.thigh_plane, g.shank_plane, g.shoulder_plane
    along = k[:, 0] * c2 - k[:, 1] * s2 + f[:, 0] * c23 - f[:, 1] * s23
    up = s[:, 1] + k[:, 0] * s2 + k[:, 1] * c2 + f[:, 0] * s23 + f[:, 1] * c23
    lateral = g.lateral_offset_m
    c1, s1 = np.cos(t1), np.sin(t1)
    y_up = c1 * up - s1 * lateral
    y_across = s1 * up + c1 * lateral
    feet = np.empty(q.shape, dtype=float)
    feet[..., 0] = g.hip_m[:, 0] + s[:, 0] + along
    feet[..., 1] = g.hip_m[:, 1] + y_up * g.plane_up[:, 1] + y_across * g.pitch_axis[:, 1]
    feet[..., 2] = g.hip_m[:, 2] + y_up * g.plane_up[:, 2] + y_across * g.pitch_axis[:, 2]
    return feet


def leg_plane_height_m(angles_rad: np.ndarray, robot: Robot) -> np.ndarray:
    """(..., 4) z': the foot's height in its rolled leg plane above the hip roll axis, for URDF
    joint angles ``(..., 4, 3)``. The IK's first choice is a foot below the axis (z' < 0)."""
    g = robot.legs
    psi = np.asarray(angles_rad, dtype=float) * joint_signs(robot)
    t2 = psi[..., 1]
    t23 = t2 + psi[..., 2]
    k, f, s = g.thigh_plane, g.shank_plane, g.shoulder_plane
    return (
        s[:, 1]
        + k[:, 0] * np.sin(t2)
        + k[:, 1] * np.cos(t2)
        + f[:, 0] * np.sin(t23)
        + (f[:, 1] * np.cos(t23))
    )


def forward_kinematics(angles_rad: np.ndarray, robot: Robot) -> np.ndarray:
    """Foot contact points in the body frame (m) for URDF joint angles ``(..., 4, 3)``; for the
    paper's layout equations (1)-(4)."""
    feet = _foot_points(np.asarray(angles_rad, dtype=float), robot)
    if robot.sphere_feet:
        feet += robot.foot_contact_offset_m
    return feet


def _foot_points(q: np.ndarray, robot: Robot) -> np.ndarray:
    """The foot points (a sphere foot's centre) in the body frame."""
    if robot.paper is None:
        return _general_forward(q, robot)
    t1, t2, t3 = q[..., 0], q[..., 1], q[..., 2]
    t23 = t2 + t3
    reach = robot.l1_m + robot.l2_m * np.cos(t2) + robot.l3_m * np.cos(t23)
    hip = robot.hip_positions_m
    feet = np.empty(q.shape, dtype=float)
    feet[..., 0] = hip[:, 0] + robot.l2_m * np.sin(t2) + robot.l3_m * np.sin(t23)
    feet[..., 1] = hip[:, 1] + LEG_SIGN_Y * np.sin(t1) * reach
    feet[..., 2] = hip[:, 2] - np.cos(t1) * reach
    return feet


def knee_signs(knee_sign: float | np.ndarray | None) -> np.ndarray:
    """Per-leg knee bend direction relative to the robot's default branch: +1 keeps it, -1
    mirrors it (for the paper's robot +1 is the paper's θ3 >= 0 branch)."""
    if knee_sign is None:
        return np.ones(4)
    signs = np.broadcast_to(np.asarray(knee_sign, dtype=float), (4,))
    if not np.all(np.abs(signs) == 1.0):
        raise ValueError("knee_sign must be +1 or -1 for each leg")
    return np.array(signs)


# Targets solved per block: small enough that every temporary stays in cache and is reused by the
# allocator instead of being page-faulted in afresh, large enough that numpy's call overhead fades.
_BLOCK_LEGS = 16384
# The general form works on one leg at a time, so its blocks can be larger.
_GENERAL_BLOCK_LEGS = 2 * _BLOCK_LEGS


def _half_angle_atan2(y: np.ndarray, x: np.ndarray, norm: np.ndarray | float) -> np.ndarray:
    """atan2(y, x) as 2·atan(y / (|(x, y)| + x)), given the norm: one atan instead of atan2.

    numpy's atan2 costs about 2.5× its atan; the half-angle form is exact away from ±π, and at
    ±π (x <= 0, y = 0) it returns π.
    """
    denominator = x + norm
    ratio = np.divide(y, denominator)
    angle = np.arctan(ratio, out=ratio)
    angle *= 2.0
    np.copyto(angle, np.pi, where=denominator <= 0.0)
    return angle


# --- the paper's leg (the fast path) -------------------------------------------------------------


def _solve_paper_block(
    p: np.ndarray, robot: Robot, signs: np.ndarray, angles: np.ndarray
) -> np.ndarray:
    """Solve targets ``p`` (n, 4, 3) into ``angles`` (n, 4, 3); return the reach status (n, 4)."""
    hip = robot.hip_positions_m
    l1, l2, l3 = robot.l1_m, robot.l2_m, robot.l3_m

    lateral = p[..., 1] - hip[:, 1]
    lateral *= LEG_SIGN_Y  # s1·R
    down = hip[:, 2] - p[..., 2]  # c1·R
    forward = p[..., 0] - hip[:, 0]  # E = px - b
    d = lateral * lateral
    d += down * down
    np.sqrt(d, out=d)  # R
    angles[..., 0] = _half_angle_atan2(lateral, down, d)  # (5)

    # D = -s1·py - c1·pz - w·s1 - h·c1 - L1 reduces to R - L1 in the leg's rolled plane.
    d -= l1
    c3 = d * d
    c3 += forward * forward
    c3 -= l2 * l2 + l3 * l3
    c3 *= 1.0 / (2.0 * l2 * l3)
    # Written as not-within so a NaN (a non-finite or overflowing target) is out of reach too.
    status = (~(c3 <= 1.0)).view(np.int8) * np.int8(IKStatus.OUT_OF_REACH)
    status[c3 < -1.0] = IKStatus.INSIDE_INNER_LIMIT
    np.clip(c3, -1.0, 1.0, out=c3)

    s3 = c3 * c3
    np.subtract(1.0, s3, out=s3)
    np.sqrt(s3, out=s3)
    s3 *= signs
    # (7) θ3 = acos(c3) on the chosen knee branch, as the angle of (c3, s3).
    angles[..., 2] = _half_angle_atan2(s3, c3, 1.0)
    s3 *= l3  # L3·s3
    k = c3
    k *= l3
    k += l2  # K = L2 + L3·c3
    # (6) with both roots folded into one angle: tan θ2 = (K·E - L3·s3·D) / (K·D + L3·s3·E).
    y2 = k * forward
    y2 -= s3 * d
    x2 = k * d
    x2 += s3 * forward
    norm = x2 * x2
    norm += y2 * y2
    np.sqrt(norm, out=norm)
    angles[..., 1] = _half_angle_atan2(y2, x2, norm)
    return status


# --- the general leg -----------------------------------------------------------------------------


@dataclass(frozen=True)
class _LegConstants:
    """One leg's constants of the general closed form, as plain floats: numpy multiplies an
    array by a Python float at full speed, by a per-leg column at a third of it, so the general
    form solves one leg at a time over contiguous arrays.

    Every angle comes out turned by its joint's limit centre μ, so that one arctangent lands it
    in [μ - π, μ + π]: the target is read in a basis turned by σ·μ, and so on.
    """

    # The target about the roll axis, Y·e^(-iσ1μ1) = (py·uy + pz·uz - u0) + i(py·vy + pz·vz - v0).
    uy: float
    uz: float
    u0: float
    vy: float
    vz: float
    v0: float
    lateral: float  # ℓ
    lateral_sq: float  # ℓ²
    # The target from the shoulder in the leg plane, turned by -(arg K + σ2μ2):
    # T' = (px·cb + z'·sb - t0) + i(z'·cb - px·sb - t1).
    cb: float
    sb: float
    t0: float
    t1: float
    links_sq: float  # |K|² + |F|²
    inv_2kf: float  # 1 / (2|K||F|)
    thigh: float  # |K|
    shank: float  # |F|
    # The knee's bend φ = ψ3 + δ, turned by -(δ + σ3μ3): e^(iφ)·(cg - i·sg).
    cg: float
    sg: float
    sign: tuple[float, float, float]  # σ
    centre: tuple[float, float, float]  # μ
    half_range: tuple[float, float, float]  # half the limits' span, plus the tolerance


_GENERAL: weakref.WeakKeyDictionary[Robot, tuple[_LegConstants, ...]] = weakref.WeakKeyDictionary()


def _tidy(values: np.ndarray) -> np.ndarray:
    """Cosines and sines within round-off of 0 or ±1 made exact (cos(-π/2) is 6e-17), so the
    solver can skip multiplying by them."""
    values = np.array(values, dtype=float)
    for exact in (0.0, 1.0, -1.0):
        values[np.abs(values - exact) < 1e-15] = exact
    return values


def _triple(values: np.ndarray) -> tuple[float, float, float]:
    return float(values[0]), float(values[1]), float(values[2])


def _general_legs(robot: Robot) -> tuple[_LegConstants, ...]:
    """The robot's four ``_LegConstants``, computed once per robot."""
    cached = _GENERAL.get(robot)
    if cached is not None:
        return cached
    g = robot.legs
    sign = joint_signs(robot)
    centre = 0.5 * (robot.joint_lower_rad + robot.joint_upper_rad)
    half_range = 0.5 * (robot.joint_upper_rad - robot.joint_lower_rad)
    up, across = g.plane_up, g.pitch_axis
    alpha = sign[:, 0] * centre[:, 0]
    ca, sa = _tidy(np.cos(alpha))[:, None], _tidy(np.sin(alpha))[:, None]
    u = ca * up + sa * across
    v = ca * across - sa * up
    k, f, s = g.thigh_plane, g.shank_plane, g.shoulder_plane
    thigh, shank = np.hypot(k[:, 0], k[:, 1]), np.hypot(f[:, 0], f[:, 1])
    beta = np.arctan2(k[:, 1], k[:, 0]) + sign[:, 1] * centre[:, 1]
    cb, sb = _tidy(np.cos(beta)), _tidy(np.sin(beta))
    shoulder_x = g.hip_m[:, 0] + s[:, 0]
    gamma = g.knee_bend_at_zero_rad + sign[:, 2] * centre[:, 2]
    columns = {
        "uy": u[:, 1],
        "uz": u[:, 2],
        "u0": np.sum(g.hip_m[:, 1:] * u[:, 1:], axis=-1),
        "vy": v[:, 1],
        "vz": v[:, 2],
        "v0": np.sum(g.hip_m[:, 1:] * v[:, 1:], axis=-1),
        "lateral": g.lateral_offset_m,
        "lateral_sq": g.lateral_offset_m**2,
        "cb": cb,
        "sb": sb,
        "t0": shoulder_x * cb + s[:, 1] * sb,
        "t1": s[:, 1] * cb - shoulder_x * sb,
        "links_sq": thigh**2 + shank**2,
        "inv_2kf": 1.0 / (2.0 * thigh * shank),
        "thigh": thigh,
        "shank": shank,
        "cg": _tidy(np.cos(gamma)),
        "sg": _tidy(np.sin(gamma)),
    }
    legs = tuple(
        _LegConstants(
            **{name: float(value[i]) for name, value in columns.items()},
            sign=_triple(sign[i]),
            centre=_triple(centre[i]),
            half_range=_triple(half_range[i] + LIMIT_TOLERANCE_RAD),
        )
        for i in range(4)
    )
    _GENERAL[robot] = legs
    return legs


def _linear(
    a: np.ndarray, ka: float, b: np.ndarray, kb: float, k0: float, out: np.ndarray, tmp: np.ndarray
) -> None:
    """out = a·ka + b·kb - k0, skipping the zero terms and unit factors (an upright leg with a
    symmetric hip reads its target about the roll axis without a multiplication)."""
    terms = [(x, k) for x, k in ((a, ka), (b, kb)) if k != 0.0]
    if not terms:
        out.fill(-k0)
        return
    (x, k), rest = terms[0], terms[1:]
    if k == 1.0:
        np.copyto(out, x)
    elif k == -1.0:
        np.negative(x, out=out)
    else:
        np.multiply(x, k, out=out)
    for x, k in rest:
        if k == 1.0:
            out += x
        elif k == -1.0:
            out -= x
        else:
            np.multiply(x, k, out=tmp)
            out += tmp
    if k0:
        out -= k0


def _half_angle_into(
    y: np.ndarray, x: np.ndarray, norm: np.ndarray | float, mask: np.ndarray
) -> np.ndarray:
    """``_half_angle_atan2`` in place: x becomes the denominator, y the angle (returned)."""
    x += norm
    np.divide(y, x, out=y)
    np.arctan(y, out=y)
    y *= 2.0
    np.less_equal(x, 0.0, out=mask)
    np.copyto(y, np.pi, where=mask)
    return y


def _solve_general(
    px: np.ndarray,
    py: np.ndarray,
    pz: np.ndarray,
    c: _LegConstants,
    branch: float,
    side: float,
    out: tuple[np.ndarray, np.ndarray, np.ndarray],
    status: np.ndarray,
    beyond: tuple[np.ndarray, np.ndarray, np.ndarray],
    work: np.ndarray,
    masks: np.ndarray,
) -> None:
    """Solve one leg's targets (px, py, pz) into its hip, shoulder and knee angles ``out``, its
    ``status`` and the joints beyond their limits ``beyond`` (all may be strided views; status
    and beyond must come zeroed: only what is not OK or not False is written). ``side`` -1 puts
    the foot below the roll axis, +1 above it. ``work`` (5, n) and ``masks`` (2, n) bool are
    scratch, and so are the targets: they are overwritten."""
    w0, w1, w2, w3, w4 = work
    m0, m1 = masks
    yr, tmp, yi, r2, z = w0, w1, w2, w3, w4
    _linear(py, c.uy, pz, c.uz, c.u0, yr, tmp)
    _linear(py, c.vy, pz, c.vz, c.v0, yi, tmp)
    np.multiply(yr, yr, out=r2)
    np.multiply(yi, yi, out=tmp)
    r2 += tmp  # |Y|²
    np.subtract(r2, c.lateral_sq, out=z)
    np.sqrt(z, out=z)  # NaN inside the hip's inner limit: caught below
    z *= side  # z', the foot's height in the rolled leg plane

    # The hip: ψ1 = arg(Y·conj(z' + iℓ)), and |Y|·|z' + iℓ| = |Y|².
    x1 = np.multiply(yr, z, out=tmp)
    if c.lateral:
        np.multiply(yi, c.lateral, out=py)
        x1 += py
    yi *= z
    if c.lateral:
        np.multiply(yr, c.lateral, out=py)
        yi -= py
    hip = _half_angle_into(yi, x1, r2, m0)  # in w2

    # The target from the shoulder in the leg plane, turned: T'.
    tr, ti = w0, w1
    _linear(px, c.cb, z, c.sb, c.t0, tr, py)
    _linear(z, c.cb, px, -c.sb, c.t1, ti, py)
    t2 = np.multiply(tr, tr, out=z)
    np.multiply(ti, ti, out=py)
    t2 += py  # |T|²

    # The knee: law of cosines.
    cosk = t2
    cosk -= c.links_sq
    cosk *= c.inv_2kf
    # Written as not-within so a NaN (a non-finite or overflowing target) is unsolved too.
    unsolved = np.abs(cosk, out=pz)
    np.less_equal(unsolved, 1.0, out=m1)
    np.logical_not(m1, out=m1)
    if c.lateral:
        np.less(r2, c.lateral_sq, out=m0)
        m1 |= m0
    if m1.any():
        _reach_status(cosk, r2 if c.lateral else None, c.lateral_sq, m1, status)
    np.minimum(cosk, 1.0, out=cosk)
    np.maximum(cosk, -1.0, out=cosk)
    sink = np.multiply(cosk, cosk, out=w3)
    np.subtract(1.0, sink, out=sink)
    np.sqrt(sink, out=sink)
    sink *= branch
    kr, ki = px, py
    _linear(cosk, c.cg, sink, c.sg, 0.0, kr, pz)
    _linear(sink, c.cg, cosk, -c.sg, 0.0, ki, pz)
    knee = _half_angle_into(ki, kr, 1.0, m0)  # in py

    # The shoulder: ψ2 = arg(T·conj(|K| + |F|·e^(iφ))) - arg K.
    ar = cosk
    ar *= c.shank
    ar += c.thigh
    ai = sink
    ai *= c.shank
    x2 = np.multiply(tr, ar, out=px)
    np.multiply(ti, ai, out=pz)
    x2 += pz
    ti *= ar
    tr *= ai
    ti -= tr
    norm = np.multiply(x2, x2, out=ar)
    np.multiply(ti, ti, out=pz)
    norm += pz
    np.sqrt(norm, out=norm)
    shoulder = _half_angle_into(ti, x2, norm, m0)  # in w1

    # Limits: |angle - μ| against half the range, before the angle is moved to its window.
    any_beyond = m1
    for j, angle in enumerate((hip, shoulder, knee)):
        if c.sign[j] < 0:
            np.negative(angle, out=angle)
        outside = np.abs(angle, out=w4)
        np.greater(outside, c.half_range[j], out=m0)
        if m0.any():
            beyond[j][...] = m0
            any_beyond |= m0
        angle += c.centre[j]
        out[j][...] = angle
    if any_beyond.any():
        # Solved but beyond a limit: JOINT_LIMIT (the unsolved keep their reach status).
        any_beyond &= status == IKStatus.OK
        status[any_beyond] = IKStatus.JOINT_LIMIT


def _reach_status(
    cosk: np.ndarray,
    r2: np.ndarray | None,
    lateral_sq: float,
    unsolved: np.ndarray,
    status: np.ndarray,
) -> None:
    """Mark the unsolved targets: out of reach, or inside the inner limit (the knee folded
    closer than it can, or the target nearer the hip roll axis than the lateral offset)."""
    status[unsolved] = IKStatus.OUT_OF_REACH
    inner = cosk < -1.0
    if r2 is not None:
        inner |= r2 < lateral_sq
    status[inner] = IKStatus.INSIDE_INNER_LIMIT


def _solve_general_block(
    p: np.ndarray,
    robot: Robot,
    branch: np.ndarray,
    angles: np.ndarray,
    status: np.ndarray,
    beyond: np.ndarray,
    buffer: np.ndarray,
    work: np.ndarray,
    masks: np.ndarray,
) -> None:
    """Solve targets ``p`` (n, 4, 3) into ``angles`` (n, 4, 3), their ``status`` (n, 4) and
    ``beyond`` (n, 4, 3), both zeroed, one leg at a time over contiguous copies of its
    coordinates."""
    n = p.shape[0]
    legs_first = buffer[:, :, :n]
    np.copyto(legs_first, p.transpose(2, 1, 0))
    for i, c in enumerate(_general_legs(robot)):
        _solve_general(
            legs_first[0, i],
            legs_first[1, i],
            legs_first[2, i],
            c,
            float(branch[i]),
            -1.0,
            (angles[:, i, 0], angles[:, i, 1], angles[:, i, 2]),
            status[:, i],
            (beyond[:, i, 0], beyond[:, i, 1], beyond[:, i, 2]),
            work[:, :n],
            masks[:, :n],
        )


def _solve_other_side(
    flat: np.ndarray,
    robot: Robot,
    branch: np.ndarray,
    angles: np.ndarray,
    status: np.ndarray,
    beyond: np.ndarray,
) -> None:
    """Try the targets left unsolved once more with the foot above the hip roll axis; keep the
    new angles where that solves them. Arrays are (n, 4, ...), changed in place."""
    for leg, c in enumerate(_general_legs(robot)):
        rows = np.flatnonzero(status[:, leg] != IKStatus.OK)
        if not rows.size:
            continue
        p = np.ascontiguousarray(flat[rows, leg].T)  # (3, m)
        q = np.empty((3, rows.size))
        again = np.zeros(rows.size, dtype=np.int8)
        outside = np.zeros((3, rows.size), dtype=bool)
        _solve_general(
            p[0],
            p[1],
            p[2],
            c,
            float(branch[leg]),
            1.0,
            (q[0], q[1], q[2]),
            again,
            (outside[0], outside[1], outside[2]),
            np.empty((5, rows.size)),
            np.empty((2, rows.size), dtype=bool),
        )
        solved = again == IKStatus.OK
        if solved.any():
            angles[rows[solved], leg] = q.T[solved]
            status[rows[solved], leg] = IKStatus.OK
            beyond[rows[solved], leg] = False


def inverse_kinematics(
    feet_body_m: np.ndarray,
    robot: Robot,
    knee_sign: float | np.ndarray | None = None,
) -> IKResult:
    """URDF joint angles for foot targets in the body frame ``(..., 4, 3)``; for the paper's
    layout equations (5)-(7). ``knee_sign`` +1 (default) is each leg's ``robot.knee_branch``,
    -1 the mirrored branch."""
    p = np.asarray(feet_body_m, dtype=float)
    if p.shape[-2:] != (4, 3):
        raise ValueError(f"foot targets must be shaped (..., 4, 3), not {p.shape}")
    if robot.sphere_feet:
        p = p - robot.foot_contact_offset_m  # the sphere's centre, one radius above the target
    branch = robot.knee_branch * knee_signs(knee_sign)
    flat = p.reshape(-1, 4, 3)
    angles = np.empty(flat.shape, dtype=float)
    status = np.empty(flat.shape[:-1], dtype=np.int8)
    lower = robot.joint_lower_rad - LIMIT_TOLERANCE_RAD
    upper = robot.joint_upper_rad + LIMIT_TOLERANCE_RAD
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if robot.paper is not None:
            rows = max(1, _BLOCK_LEGS // 4)
            for start in range(0, flat.shape[0], rows):
                block = slice(start, start + rows)
                status[block] = _solve_paper_block(flat[block], robot, branch, angles[block])
        else:
            # The general form checks the limits as it goes, one leg at a time, and writes only
            # what is not OK and not False.
            status = np.zeros(flat.shape[:-1], dtype=np.int8)
            beyond = np.zeros(flat.shape, dtype=bool)
            rows = max(1, min(_GENERAL_BLOCK_LEGS // 4, flat.shape[0]))
            buffer = np.empty((3, 4, rows))
            work = np.empty((5, rows))
            masks = np.empty((2, rows), dtype=bool)
            for start in range(0, flat.shape[0], rows):
                block = slice(start, start + rows)
                _solve_general_block(
                    flat[block],
                    robot,
                    branch,
                    angles[block],
                    status[block],
                    beyond[block],
                    buffer,
                    work,
                    masks,
                )
        # A non-finite or unreachable target may leave NaN angles behind: zero them, not ok.
        unsolved = np.flatnonzero(status.reshape(-1) != IKStatus.OK)
        if unsolved.size:
            leg_angles = angles.reshape(-1, 3)[unsolved]
            leg_angles[~np.isfinite(leg_angles)] = 0.0
            angles.reshape(-1, 3)[unsolved] = leg_angles
            if robot.paper is None:
                target_rows, legs = np.divmod(unsolved, 4)
                beyond[target_rows, legs] = (leg_angles < lower[legs]) | (leg_angles > upper[legs])

        if robot.paper is not None:
            beyond = (angles < lower) | (angles > upper)
            any_beyond = beyond[..., 0] | beyond[..., 1] | beyond[..., 2]
            status[(status == IKStatus.OK) & any_beyond] = IKStatus.JOINT_LIMIT
            if any_beyond.any():
                unsolved = np.flatnonzero(status.reshape(-1) != IKStatus.OK)
        if unsolved.size:
            _solve_other_side(flat, robot, branch, angles, status, beyond)
    return IKResult(
        angles_rad=angles.reshape(p.shape),
        ok=(status == IKStatus.OK).reshape(p.shape[:-1]),
        status=status.reshape(p.shape[:-1]),
        beyond_limit=beyond.reshape(p.shape),
    )


def leg_chain_points(angles_rad: np.ndarray, robot: Robot) -> np.ndarray:
    """Hip, shoulder, knee and foot positions in the body frame, ``(..., 4, 4, 3)``.

    The same chain as the forward kinematics, stopped at each joint; the last point equals
    ``forward_kinematics`` (the contact point).
    """
    points = _chain_points(np.asarray(angles_rad, dtype=float), robot)
    if robot.sphere_feet:
        points[..., 3, :] += robot.foot_contact_offset_m
    return points


def _chain_points(q: np.ndarray, robot: Robot) -> np.ndarray:
    if robot.paper is None:
        return _general_chain_points(q, robot)
    t1, t2 = q[..., 0], q[..., 1]
    t23 = t2 + q[..., 2]
    hip = np.broadcast_to(robot.hip_positions_m, q.shape).copy()
    s1 = np.sin(t1) * LEG_SIGN_Y
    c1 = np.cos(t1)
    # Distance down the rolled leg plane and forward, at the shoulder, knee and foot.
    down = np.stack(
        [
            np.full(t1.shape, robot.l1_m),
            robot.l1_m + robot.l2_m * np.cos(t2),
            robot.l1_m + robot.l2_m * np.cos(t2) + robot.l3_m * np.cos(t23),
        ],
        axis=-1,
    )
    forward = np.stack(
        [
            np.zeros(t1.shape),
            robot.l2_m * np.sin(t2),
            robot.l2_m * np.sin(t2) + robot.l3_m * np.sin(t23),
        ],
        axis=-1,
    )
    points = np.empty((*q.shape[:-1], 4, 3))
    points[..., 0, :] = hip
    points[..., 1:, 0] = hip[..., None, 0] + forward
    points[..., 1:, 1] = hip[..., None, 1] + s1[..., None] * down
    points[..., 1:, 2] = hip[..., None, 2] - c1[..., None] * down
    return points


def _general_chain_points(q: np.ndarray, robot: Robot) -> np.ndarray:
    g = robot.legs
    psi = q * joint_signs(robot)
    t2 = psi[..., 1]
    t23 = t2 + psi[..., 2]
    k, f, s = g.thigh_plane, g.shank_plane, g.shoulder_plane
    thigh = (k[:, 0] + 1j * k[:, 1]) * np.exp(1j * t2)
    shank = (f[:, 0] + 1j * f[:, 1]) * np.exp(1j * t23)
    shoulder = np.broadcast_to(s[:, 0] + 1j * s[:, 1], t2.shape)
    # (..., 4, 3) in the leg plane (x + i·up) and along ñ, at the shoulder, knee and foot.
    plane = np.stack([shoulder, shoulder + thigh, shoulder + thigh + shank], axis=-1)
    across = np.stack([s[:, 2], s[:, 2] + k[:, 2], g.lateral_offset_m], axis=-1) * np.ones(
        (*t2.shape, 1)
    )
    about_roll = np.exp(1j * psi[..., 0])[..., None] * (plane.imag + 1j * across)
    points = np.empty((*q.shape[:-1], 4, 3))
    points[..., 0, :] = g.hip_m
    points[..., 1:, 0] = g.hip_m[:, None, 0] + plane.real
    for axis in (1, 2):
        points[..., 1:, axis] = (
            g.hip_m[:, None, axis]
            + about_roll.real * g.plane_up[:, None, axis]
            + about_roll.imag * g.pitch_axis[:, None, axis]
        )
    return points
