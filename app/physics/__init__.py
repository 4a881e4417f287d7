"""The physics check: does the planned trot really walk? A MuJoCo rigid-body run of the keyframes.

- ``model``: the MuJoCo model built from the robot's URDF, with hobby-servo actuators.
- ``playback``: what the servo controller commands between keyframes (linear or step).
- ``run``: ``simulate`` (blocking); ``job``: ``start_simulation``, the designer's background run
  in a child process.
- ``metrics``: what is measured and how; ``result``: the run's metrics and time series.

Each name is imported from its module when first used, so that the designer, which only starts
runs in a child process, does not import MuJoCo itself.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from app.core.lazy_exports import lazy_exports

_MODULE_OF = {
    "PhysicsProcessError": "job",
    "SimulationJob": "job",
    "start_simulation": "job",
    "PhysicsMetrics": "metrics",
    "ContactSettings": "model",
    "QuadrupedModel": "model",
    "build_model": "model",
    "mjcf_from_robot": "model",
    "INTERPOLATIONS": "playback",
    "commanded_angles": "playback",
    "PhysicsResult": "result",
    "InfeasiblePlanError": "run",
    "PhysicsUnstableError": "run",
    "SimulationCancelledError": "run",
    "simulate": "run",
    "SimulationSettings": "settings",
}

__all__ = [
    "INTERPOLATIONS",
    "ContactSettings",
    "InfeasiblePlanError",
    "PhysicsMetrics",
    "PhysicsProcessError",
    "PhysicsResult",
    "PhysicsUnstableError",
    "QuadrupedModel",
    "SimulationCancelledError",
    "SimulationJob",
    "SimulationSettings",
    "build_model",
    "commanded_angles",
    "mjcf_from_robot",
    "simulate",
    "start_simulation",
]

if TYPE_CHECKING:
    from app.physics.job import PhysicsProcessError, SimulationJob, start_simulation
    from app.physics.metrics import PhysicsMetrics
    from app.physics.model import ContactSettings, QuadrupedModel, build_model, mjcf_from_robot
    from app.physics.playback import INTERPOLATIONS, commanded_angles
    from app.physics.result import PhysicsResult
    from app.physics.run import (
        InfeasiblePlanError,
        PhysicsUnstableError,
        SimulationCancelledError,
        simulate,
    )
    from app.physics.settings import SimulationSettings


__getattr__, __dir__ = lazy_exports(__name__, _MODULE_OF, globals(), __all__)
