"""The gait library: named phase offsets of (LF, RF, RH, LH) with their default duty factors.

A leg's phase is t / T + offset (mod 1); it is on the ground while its phase is below β, so it
touches down when its phase wraps to 0.

- ``trot``: the paper's diagonal pairs LF+RH and RF+LH half a cycle apart (section 3), β = ½.
- ``walk``: a four-beat crawl, one foot at a time in the order LH, LF, RH, RF, a quarter cycle
  apart; it needs β >= ¾ to keep three feet down at all times (default β = 0.8, which leaves a
  short four-foot phase between swings).
- ``pace``: the lateral pairs LF+LH and RF+RH half a cycle apart, β = ½.
- ``bound``: the front pair and the hind pair half a cycle apart, β = ½.
- ``pronk``: all four feet together. At constant body height it always leaves a phase with no
  foot down, which the planner reports as a support gap (``no_support``): a pronk needs a
  ballistic flight the constant-height planner does not make.
- ``custom``: the offsets as given in ``phase_offsets``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

GaitName = Literal["trot", "walk", "pace", "bound", "pronk", "custom"]


@dataclass(frozen=True)
class GaitPattern:
    phase_offsets: tuple[float, float, float, float]  # LF, RF, RH, LH
    default_duty: float
    min_duty: float  # below this the gait is not itself (the walk loses its three feet down)


GAITS: dict[str, GaitPattern] = {
    "trot": GaitPattern((0.0, 0.5, 0.0, 0.5), 0.5, 0.0),
    "walk": GaitPattern((0.75, 0.25, 0.5, 0.0), 0.8, 0.75),
    "pace": GaitPattern((0.0, 0.5, 0.5, 0.0), 0.5, 0.0),
    "bound": GaitPattern((0.0, 0.0, 0.5, 0.5), 0.5, 0.0),
    "pronk": GaitPattern((0.0, 0.0, 0.0, 0.0), 0.5, 0.0),
}
GAIT_NAMES: tuple[str, ...] = (*GAITS, "custom")


def gait_of(phase_offsets: tuple[float, ...]) -> str:
    """The library name whose offsets these are, else ``custom``."""
    for name, pattern in GAITS.items():
        if tuple(phase_offsets) == pattern.phase_offsets:
            return name
    return "custom"
