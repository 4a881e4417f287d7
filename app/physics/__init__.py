"""The physics check: does the planned trot really walk? A MuJoCo rigid-body run of the keyframes.

- ``model``: the MuJoCo model built from the robot's URDF, with hobby-servo actuators.
- ``playback``: what the servo controller commands between keyframes (linear or step).
- ``run``: ``simulate`` (blocking); ``job``: ``start_simulation``, the designer's background run
  in a child process.
- ``metrics``: what is measured and how; ``result``: the run's metrics and time series.
"""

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
