"""Body sway: keep the robot's balance point over the support diagonal of a trot.

Section 4.2 of Li, Li, Rong and Meng (2011) moves the body at constant height and constant
velocity, B0(t) = (v·t, 0, H) with v = a / T, while the support feet stay fixed on the ground. In a
trot only the two diagonal feet carry the robot, and the line between them passes under the body
centre only at mid-stance: at touch-down and lift-off the centre is a·β/2 behind or ahead of it,
a·β/2 · w / √(b² + w²) ≈ 1.6 cm off the line for the paper's robot (and the whole robot's centre
of mass sits another centimetre behind the body centre, the thighs slanting back), so the robot
tips about that line with the time constant √(z/g) ≈ 0.1 s. This module extends 4.2's body with a
horizontal offset; the height, the timing and every world foot of the paper stay as they are, so
the support feet still stand still and only the body-frame feet (and the IK) change:

    B(t) = B0(t) + sway · s(t),    s = (s_x, s_y)

- Centre of mass: ``app.model.mass`` (every URDF link's mass, each leg posed by its joint
  angles at that instant).
- Support lines: each interval of the cycle with exactly two feet down (a diagonal in a trot) has
  the line through those two feet, fixed in the world while they are down.
- Target point P(t) on the lines. Its x is 4.2's constant-velocity progression, placed so that
  at each switch from line j to line j+1 (the middle of the gap between them: the switch instant
  at β = 0.5, the middle of the four-foot overlap at β > 0.5) it is where the two lines cross,
  the one point on both; between switches it moves with B0 (a constant offset in a symmetric
  trot). Its y is on the current line at that x, y_j(x) = y_a + (x - x_a)·(y_b - y_a)/(x_b - x_a),
  blended into the next line over at least ``BLEND_HALF_WINDOW`` of the period either side of
  each switch with the quintic smootherstep w(u) = 6u⁵ - 15u⁴ + 10u³ (zero slope and curvature
  at both ends): y(t) = (1 - w)·y_j(x) + w·y_j+1(x). At β = 0.5 the lines cross at P's x, so the
  blend only rounds the corner of the zigzag; P is a fraction of a millimetre off the line at
  every two-leg instant and its velocity and acceleration are continuous.
- ``sway_zmp`` = 0: the CoM follows P (the static balance the issue asks for).
  ``sway_zmp`` = z in (0, 1]: the zero-moment point of the cart-table model, c - τ²·c̈ with
  τ² = z·c_z/g, follows P instead; the periodic CoM path is each harmonic ω of P divided by
  1 + τ²ω² (the CoM sways less than P, and smoothly). Measured in the physics check this walks
  better than the static CoM at every swing height (docs/physics_and_balance.md).
- s(t) solves c(t) = target per instant, c being the world CoM of the robot posed by the IK of
  the feet relative to B0(t) + s: Newton's method on each instant's 2 x 2 problem, all instants
  at once, to ``SOLVE_TOLERANCE_M`` in three IK passes. It is solved at ``CYCLE_SAMPLES`` instants
  of one cycle and kept as its Fourier series (``SwayProfile``): smooth, periodic (the plan loops),
  and cheap at any instant.
- ``sway`` in [0, 1] scales s: 0 is exactly the paper's constant-velocity body (none of this
  runs), 1 puts the balance point on the support line.
- All of it is worked out in the paper body's own heading frame (``app.planning.body_path``'s arc),
  where the motion repeats every cycle, so it holds on a turn, crabbing and walking backward too.

A support line running side to side (a bound's front pair) cannot be reached sideways: its target
is the midpoint of its two feet. Lines too close to parallel to cross (a pace) keep the paper's
CoM x at the switch. An interval with no support line (three or four feet down, or none) is only
ever a blend between its neighbours.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from app.model.mass import MassModel
from app.planning import body_path

# Half the blend window around each support-line switch, as a fraction of the period (minimum;
# a longer gap between the two lines, such as a four-foot overlap, widens it to the gap).
BLEND_HALF_WINDOW = 0.05
# Instants per cycle the sway is solved at (a power of 2 for the FFT); in between, the Fourier
# series of the solution.
CYCLE_SAMPLES = 128
GRAVITY_MPS2 = 9.81
# A harmonic of the solved sway smaller than this (m) is left out of its Fourier series (the
# solver's own tolerance leaves a floor of about 1e-8 m per harmonic).
_NEGLIGIBLE_HARMONIC_M = 1e-7
# The solver stops when every instant's CoM is this close to its target (m).
SOLVE_TOLERANCE_M = 1e-5
MAX_SOLVE_ITERATIONS = 12
# Body offset (m) the solver probes the CoM's response with: about the size of the sway.
_PROBE_M = 0.015
_PROBE_EVERY = 8
# A support line whose x extent is below this share of its length counts as side to side.
_MIN_LINE_SLANT = 0.25

PaperMotion = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]
JointAngles = Callable[[np.ndarray], np.ndarray]


# --- the support lines, the switches and the target ---------------------------------------------


@dataclass(frozen=True)
class SupportSchedule:
    """When each foot is down: leg phase t / T + offset below ``duty`` (section 4)."""

    period_s: float
    duty: float
    phase_offsets: tuple[float, ...]

    def contact(self, times_s: np.ndarray) -> np.ndarray:
        phase = np.mod(np.asarray(times_s)[:, None] / self.period_s + self.phase_offsets, 1.0)
        return phase < self.duty


@dataclass(frozen=True)
class SupportLine:
    """One interval of the cycle with exactly two feet down, as fractions of the period."""

    start: float  # in [0, 1)
    end: float  # > start; past 1 when the interval wraps into the next cycle
    legs: tuple[int, int]

    @property
    def middle(self) -> float:
        return 0.5 * (self.start + self.end)


def support_lines(schedule: SupportSchedule) -> list[SupportLine]:
    """The two-leg intervals of one cycle in time order (one wrapping past t = T is merged)."""
    offsets = np.asarray(schedule.phase_offsets, dtype=float)
    events = np.unique(np.mod(np.concatenate([-offsets, schedule.duty - offsets]), 1.0))
    bounds = np.append(events, events[0] + 1.0)
    middles = 0.5 * (bounds[:-1] + bounds[1:])
    down = schedule.contact(middles * schedule.period_s)
    pieces = [
        SupportLine(
            float(start), float(end), (int(np.flatnonzero(legs)[0]), int(np.flatnonzero(legs)[1]))
        )
        for start, end, legs in zip(bounds[:-1], bounds[1:], down, strict=True)
        if legs.sum() == 2
    ]
    if (
        len(pieces) > 1
        and pieces[0].legs == pieces[-1].legs
        and np.isclose(pieces[-1].end, pieces[0].start + 1.0)
    ):
        last = pieces.pop()
        pieces[0] = SupportLine(last.start, pieces[0].end + 1.0, last.legs)
        pieces.sort(key=lambda line: line.start)
    return pieces


def smootherstep(u: np.ndarray) -> np.ndarray:
    """Quintic 6u⁵ - 15u⁴ + 10u³ on [0, 1] (clipped): zero slope and curvature at both ends."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (u * (6.0 * u - 15.0) + 10.0)


_TILES = np.arange(-2.0, 3.0)


def _tiled(values: np.ndarray) -> np.ndarray:
    """``values`` (n,) repeated over the cycles -2..2: (5n,), sorted if ``values`` span < 1."""
    return (values[None, :] + _TILES[:, None]).reshape(-1)


@dataclass(frozen=True)
class SwayTarget:
    """Per instant (absolute times): the support line it leans on, the next one, the blend
    weight between them, and the two switches it lies between (for the forward target)."""

    home_time_s: np.ndarray  # (F,) middle of the home line's two-leg interval
    next_time_s: np.ndarray  # (F,) middle of the next line's interval
    home_legs: np.ndarray  # (F, 2)
    next_legs: np.ndarray  # (F, 2)
    weight: np.ndarray  # (F,) 0: on the home line, 1: on the next
    previous_switch: np.ndarray  # (F,) index of the switch before
    next_switch: np.ndarray  # (F,) index of the switch after
    switch_fraction: np.ndarray  # (F,) 0 at the switch before, 1 at the one after


@dataclass(frozen=True)
class Switches:
    """The switches of one cycle from support line k to line k + 1, as fractions of the period."""

    centre: np.ndarray  # (n,) middle of the gap between the two lines
    half_window: np.ndarray  # (n,) half the blend window
    line_middle: np.ndarray  # (n,) line k's middle; line k + 1's is the next entry (wrapped)


def switches(lines: list[SupportLine], half_window: float) -> Switches:
    """Where each switch is centred and how wide its blend is (``half_window`` of the period at
    least, the gap between the two lines at least, never past either line's own middle)."""
    start = np.array([line.start for line in lines])
    end = np.array([line.end for line in lines])
    length = end - start
    gap = np.append(start[1:], start[0] + 1.0) - end
    half = np.maximum(0.5 * gap, half_window)
    # Never past the middle of either line's own two-leg interval.
    half = np.minimum(half, 0.5 * gap + 0.5 * np.minimum(length, np.roll(length, -1)))
    return Switches(centre=end + 0.5 * gap, half_window=half, line_middle=0.5 * (start + end))


def sway_target(
    lines: list[SupportLine], sw: Switches, times_s: np.ndarray, period_s: float
) -> SwayTarget:
    """Which lines and switches each instant of ``times_s`` (any cycle) falls between."""
    n = len(lines)
    t = np.asarray(times_s, dtype=float)
    cycle = np.floor(t / period_s)
    u = t / period_s - cycle
    # Line k's zone runs to the end of the blend window after it.
    index = np.searchsorted(_tiled(sw.centre + sw.half_window), u, side="right")
    k, shift = index % n, index // n - 2
    centre = sw.centre[k] + shift
    weight = smootherstep((u - (centre - sw.half_window[k])) / (2.0 * sw.half_window[k]))
    following = (k + 1) % n
    next_shift = shift + (k + 1) // n
    legs = np.array([line.legs for line in lines])
    # The switches either side of u, for the forward target.
    centres = _tiled(sw.centre)
    after = np.searchsorted(centres, u, side="right")
    span = centres[after] - centres[after - 1]
    return SwayTarget(
        home_time_s=(cycle + shift + sw.line_middle[k]) * period_s,
        next_time_s=(cycle + next_shift + sw.line_middle[following]) * period_s,
        home_legs=legs[k],
        next_legs=legs[following],
        weight=weight,
        previous_switch=(after - 1) % n,
        next_switch=after % n,
        switch_fraction=(u - centres[after - 1]) / span,
    )


def _line_y_at(ends: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(..., ) the line through ends (..., 2, 3) at x: its y there, or its middle's y if the
    line runs side to side."""
    a, b = ends[..., 0, :], ends[..., 1, :]
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    slanted = np.abs(dx) >= _MIN_LINE_SLANT * np.hypot(dx, dy)
    safe_dx = np.where(slanted, dx, 1.0)
    along = a[..., 1] + (x - a[..., 0]) * dy / safe_dx
    return np.where(slanted, along, 0.5 * (a[..., 1] + b[..., 1]))


def _crossing_x(first: np.ndarray, second: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x where the lines through first and second ((n, 2, 3) ends) cross, and whether they do
    at a clear angle (more than about 11°)."""
    p, r = first[:, 0, :2], first[:, 1, :2] - first[:, 0, :2]
    q, s = second[:, 0, :2], second[:, 1, :2] - second[:, 0, :2]
    denominator = r[:, 0] * s[:, 1] - r[:, 1] * s[:, 0]
    crossing = np.abs(denominator) > 0.2 * np.linalg.norm(r, axis=1) * np.linalg.norm(s, axis=1)
    qp = q - p
    along = (qp[:, 0] * s[:, 1] - qp[:, 1] * s[:, 0]) / np.where(crossing, denominator, 1.0)
    return p[:, 0] + along * r[:, 0], crossing


def _ends(feet_world_m: np.ndarray, legs: np.ndarray) -> np.ndarray:
    """(F, 2, 3) the two feet ``legs`` (F, 2) of each instant's feet (F, 4, 3)."""
    return feet_world_m[np.arange(legs.shape[0])[:, None], legs]


def _solve_offset(
    target_xy: np.ndarray,
    feet_body_m: np.ndarray,
    joint_angles: JointAngles,
    mass: MassModel,
) -> np.ndarray:
    """(F, 2) horizontal body offsets s that put the CoM at ``target_xy`` (F, 2), both in the
    paper body's frame, where the feet are ``feet_body_m`` (F, 4, 3): the offset body sees
    them at feet - s.

    Newton's method on each instant's 2 x 2 problem, all instants at once (F instants evenly
    spread over one cycle). The first pass also poses every ``_PROBE_EVERY``-th instant with the
    body ``_PROBE_M`` along x and along y: the Jacobian's secant at the offset's scale, taken
    round the cycle to the instants between. Later passes refine it with Broyden's update.
    """
    frames = target_xy.shape[0]

    def error(offset: np.ndarray, at: np.ndarray) -> np.ndarray:
        feet = feet_body_m[at]
        feet[..., :2] -= offset[:, None, :]
        return target_xy[at] - (offset + mass.com_body_m(joint_angles(feet))[:, :2])

    every = np.arange(frames)
    probed = every[::_PROBE_EVERY]
    steps = np.zeros((frames + 2 * probed.size, 2))
    steps[frames : frames + probed.size, 0] = _PROBE_M
    steps[frames + probed.size :, 1] = _PROBE_M
    errors = error(steps, np.concatenate([every, probed, probed]))
    e = errors[:frames]
    # The error falls as the offset grows: columns of -d(error)/d(offset) at the probed instants.
    columns = e[probed, :, None] - errors[frames:].reshape(2, probed.size, 2).transpose(1, 2, 0)
    columns /= _PROBE_M
    wrapped = np.append(probed, frames)
    jacobian = np.stack(
        [
            np.interp(every, wrapped, np.append(columns[:, i, j], columns[0, i, j]))
            for i in range(2)
            for j in range(2)
        ],
        axis=-1,
    ).reshape(frames, 2, 2)
    inverse = np.linalg.inv(jacobian)
    offset = np.zeros((frames, 2))
    for _ in range(MAX_SOLVE_ITERATIONS):
        if np.max(np.abs(e)) <= SOLVE_TOLERANCE_M:
            break
        step = np.einsum("fij,fj->fi", inverse, e)
        offset = offset + step
        e_new = error(offset, every)
        fall = e - e_new
        h_fall = np.einsum("fij,fj->fi", inverse, fall)
        step_h = np.einsum("fi,fij->fj", step, inverse)
        denominator = np.einsum("fi,fi->f", step, h_fall)
        usable = np.abs(denominator) > 1e-18
        scale = np.where(usable, 1.0 / np.where(usable, denominator, 1.0), 0.0)
        inverse += (step - h_fall)[:, :, None] * step_h[:, None, :] * scale[:, None, None]
        e = e_new
    return offset


def _in_body(points_m: np.ndarray, body_m: np.ndarray, yaw_rad: np.ndarray) -> np.ndarray:
    """World points (F, k, 3) seen from the body at (F, 3) with heading (F,): (F, k, 3)."""
    local = np.asarray(points_m, dtype=float) - body_m[:, None, :]
    local[..., :2] = body_path.rotate(local[..., :2], -yaw_rad[:, None])
    return local


def support_target_m(
    times_s: np.ndarray,
    lines: list[SupportLine],
    sw: Switches,
    period_s: float,
    motion: PaperMotion,
    joint_angles: JointAngles,
    mass: MassModel,
) -> tuple[np.ndarray, float]:
    """(F, 2) the point on the support lines each instant leans on, in the paper body's frame
    there, and the paper's CoM height (m) at the switches.

    Its x runs through the crossing of line k and line k + 1 at switch k (lines too close to
    parallel keep the paper's CoM there), moving with the body in between; its y is on the home
    line at that x, blended into the next line around each switch.
    """
    t = np.asarray(times_s, dtype=float)
    n = len(lines)
    target = sway_target(lines, sw, t, period_s)
    # One pass of the paper's motion for everything: the lines either side of each switch of
    # cycle 0, the switches, these instants, and each instant's home and next lines.
    middle_next = np.roll(sw.line_middle, -1) + (np.arange(n) == n - 1)
    parts: list[np.ndarray] = [sw.line_middle * period_s, middle_next * period_s]
    parts += [sw.centre * period_s, t, target.home_time_s, target.next_time_s]
    bodies, yaws, feet_all = motion(np.concatenate(parts))
    cuts = np.cumsum([part.size for part in parts])[:-1]
    body, yaw, feet = (np.split(array, cuts) for array in (bodies, yaws, feet_all))
    legs = np.array([line.legs for line in lines])

    # Each support line's feet stand still in the world: seen from the body at the switch, and
    # at each instant.
    before = _in_body(_ends(feet[0], legs), body[2], yaw[2])
    after = _in_body(_ends(feet[1], np.roll(legs, -1, axis=0)), body[2], yaw[2])
    cross_x, crosses = _crossing_x(before, after)
    paper_com = mass.com_body_m(joint_angles(_in_body(feet[2], body[2], yaw[2])))
    ahead = np.where(crosses, cross_x, paper_com[:, 0])

    blend = smootherstep(target.switch_fraction)
    forward = ahead[target.previous_switch] * (1.0 - blend) + ahead[target.next_switch] * blend
    home = _line_y_at(_in_body(_ends(feet[4], target.home_legs), body[3], yaw[3]), forward)
    following = _line_y_at(_in_body(_ends(feet[5], target.next_legs), body[3], yaw[3]), forward)
    sideways = (1.0 - target.weight) * home + target.weight * following
    height = float((body[2][:, 2] + paper_com[:, 2]).mean())
    return np.stack([forward, sideways], axis=-1), height


def _fourier(samples: np.ndarray) -> np.ndarray:
    """One-sided Fourier coefficients (harmonics, ...) of one period sampled at n even steps."""
    n = samples.shape[0]
    spectrum = np.fft.rfft(samples, axis=0) / n
    spectrum[1:] *= 2.0
    if n % 2 == 0:
        spectrum[-1] *= 0.5
    return spectrum


def _fourier_sum(spectrum: np.ndarray, period_s: float, times_s: np.ndarray) -> np.ndarray:
    """(F, ...) the real Fourier series ``spectrum`` (harmonics, ...) at ``times_s``."""
    t = np.asarray(times_s, dtype=float)
    turn = np.exp(2j * np.pi * np.mod(t, period_s) / period_s)
    powers = np.empty((t.size, spectrum.shape[0]), dtype=complex)
    powers[:, 0] = 1.0
    powers[:, 1:] = turn[:, None]
    np.cumprod(powers, axis=1, out=powers)
    return np.real(powers @ spectrum.reshape(spectrum.shape[0], -1)).reshape(
        t.size, *spectrum.shape[1:]
    )


@dataclass(frozen=True, eq=False)
class SwayProfile:
    """The body offsets of one cycle, solved at ``CYCLE_SAMPLES`` instants and kept as their
    Fourier series, so any instant (a keyframe, a preview frame) is a cheap sum."""

    period_s: float
    spectrum: np.ndarray  # (harmonics, 2) complex: x and y offsets

    def offsets_m(self, times_s: np.ndarray) -> np.ndarray:
        """(F, 2) horizontal body offsets (x, y) in m at ``times_s``."""
        return _fourier_sum(self.spectrum, self.period_s, times_s)


def sway_profile(
    sway: float,
    schedule: SupportSchedule,
    motion: PaperMotion,
    joint_angles: JointAngles,
    mass: MassModel,
    zmp: float = 0.0,
    half_window: float = BLEND_HALF_WINDOW,
) -> SwayProfile:
    """Solve the sway of one cycle (see the module docstring).

    ``motion(times)`` gives the paper's body (F, 3), its heading (F,) and the feet (F, 4, 3) in
    the world at any times, ``joint_angles(feet_body)`` the IK of body-frame feet (F, 4, 3).
    ``zmp`` in [0, 1] is the share of the cart-table correction: 0 puts the CoM on the support
    line, 1 the ZMP. The offsets are in the paper body's own (heading) frame: periodic, even on
    a turn.
    """
    period = schedule.period_s
    grid = np.arange(CYCLE_SAMPLES) * (period / CYCLE_SAMPLES)
    lines = support_lines(schedule)
    if sway == 0.0 or not lines:
        return SwayProfile(period, np.zeros((1, 2), dtype=complex))
    sw = switches(lines, half_window)
    relative, com_height = support_target_m(grid, lines, sw, period, motion, joint_angles, mass)
    if zmp > 0.0:
        time_constant = np.sqrt(zmp * max(com_height, 0.0) / GRAVITY_MPS2)
        spectrum = np.fft.rfft(relative, axis=0)
        omega = 2.0 * np.pi / period * np.arange(spectrum.shape[0])
        spectrum /= (1.0 + (time_constant * omega) ** 2)[:, None]
        relative = np.fft.irfft(spectrum, n=CYCLE_SAMPLES, axis=0)
    body, yaw, feet = motion(grid)
    spectrum = _fourier(_solve_offset(relative, _in_body(feet, body, yaw), joint_angles, mass))
    # The harmonics that matter: a smooth profile's fall off fast, and the sum costs per term.
    keep = np.flatnonzero(np.abs(spectrum).max(axis=1) > _NEGLIGIBLE_HARMONIC_M)
    return SwayProfile(period, sway * spectrum[: (keep[-1] + 1 if keep.size else 1)])
