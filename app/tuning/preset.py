"""A tuned gait as a preset: the figures it is kept with and where it came from.

``trotter tune`` and the designer's Tune panel both save the best trial of a study through
``app.planning.presets`` with these two documents: ``figures`` (its score and worst-world figures,
over how many worlds of how many cycles, and the targets it misses) and ``source`` (the tool, the
study, its storage, the trial and its values, the targets and the robot).
"""

from __future__ import annotations

import re
from typing import Any

from app.tuning.score import target_misses
from app.tuning.spec import TuningSpec
from app.tuning.study import TrialRecord

_NOT_IN_A_NAME = re.compile(r"[^A-Za-z0-9 _.-]")
MAX_NAME_LENGTH = 64


def default_preset_name(study: str) -> str:
    """A valid preset name from a study name (``app.planning.presets`` allows letters, digits,
    space,
    ``.``, ``_`` and ``-``, starting with a letter or digit, at most 64 characters)."""
    name = _NOT_IN_A_NAME.sub("-", study).strip(" .-_")[:MAX_NAME_LENGTH]
    return name if name and name[0].isalnum() else f"tuned {name}"[:MAX_NAME_LENGTH].rstrip()


def preset_figures(spec: TuningSpec, best: TrialRecord) -> dict[str, Any]:
    """What a tuned preset keeps of its trial's figures (worst world, or the spec's quantile)."""
    return {
        "score": best.score,
        "worst_world": best.figures,
        "quantile": spec.score.quantile,
        "worlds": len(spec.worlds),
        "cycles": spec.simulation.cycles,
        "targets_missed": target_misses(best.figures),
    }


def preset_source(
    spec: TuningSpec, study: str, storage: str, best: TrialRecord, tool: str
) -> dict[str, Any]:
    """Where a tuned preset came from; ``storage`` is shown without its password."""
    return {
        "tool": tool,
        "study": study,
        "storage": storage,
        "trial": best.number,
        "values": best.values,
        "target_speed_mps": spec.target_speed_mps,
        "target_lateral_speed_mps": spec.target_lateral_speed_mps,
        "target_yaw_rate_rad_s": spec.target_yaw_rate_rad_s,
        "robot": spec.robot,
    }
