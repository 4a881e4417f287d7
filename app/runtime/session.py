"""The one shared state of a running Trotter: gait parameters, the current plan, the servo
controller, and listeners.

The designer UI, the REST API and the servo streamer all read and change this object. Every
change re-plans at once. ``plan`` is the newest plan, feasible or not; ``active_plan`` is the
newest *feasible* one, the one the preview plays. ``upload`` sends only the current plan, and
only when it is feasible and inside the calibrated pulse ranges; the servo controller checks
both before the first byte.

A session starts from its robot's default gait (``app.planning.default_gait``; the built-in robot's
is the paper's experiment) and ``reset`` goes back to it.

``set_robot`` switches the robot: it re-plans the current parameters for the new robot (an
infeasible result shows its problems as usual), or, when they are the old robot's default gait,
takes the new robot's default; falls back for the active plan to the new robot's default gait
when the new plan is infeasible, hands the servo controller the new robot's calibration, and
tells listeners (source ``"robot"``). It is refused while a stream runs: the servos must be
stopped first.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from app.model.geometry import Robot
from app.model.robot import default_robot
from app.planning.default_gait import DefaultGaitError, robot_default_gait
from app.planning.gait import GaitParams, GaitPlan, plan
from app.runtime.drive_session import DriveSession
from app.servo.controller import ServoController
from app.servo.streamer import StreamError, StreamStatus

SWITCH_WHILE_STREAMING = "streaming: stop the servos before switching robots"

if TYPE_CHECKING:
    from app.tuning.tuner import TuningManager


@dataclass(frozen=True)
class SessionChange:
    """What a listener is told after a change."""

    params: GaitParams
    plan: GaitPlan
    active_plan: GaitPlan
    source: str  # who made the change: "ui", "api", "reset", "preset", ...


Listener = Callable[[SessionChange], None]


class Session:
    """Thread-safe holder of the gait parameters and their plans."""

    def __init__(
        self,
        robot: Robot | None = None,
        params: GaitParams | None = None,
        servo: ServoController | None = None,
        realtime: bool = False,
    ) -> None:
        """``realtime``: the default servo controller's stream thread asks for real-time
        scheduling (``app.core.realtime``); ignored when ``servo`` is given."""
        self.robot = robot or default_robot()
        self.robot_dir = self.robot.urdf_path.parent
        # The simulated servo controller is connected from the start: no hardware needed.
        self.servo = servo or ServoController(
            self.robot, robot_dir=self.robot.urdf_path.parent, realtime=realtime
        )
        if not self.servo.connected:
            self.servo.connect("sim")
        self._lock = threading.RLock()
        self._listeners: list[Listener] = []
        self._plan = plan(params or start_gait(self.robot), self.robot)
        self._active = _playable(self._plan)
        self.version = 0
        self._tuning: TuningManager | None = None
        # Live driving (app.runtime.drive_session) on the same servo controller, robot and gait.
        self.drive = DriveSession(self.servo, lambda: (self.robot, self.params))

    @property
    def params(self) -> GaitParams:
        return self._plan.params

    @property
    def plan(self) -> GaitPlan:
        return self._plan

    @property
    def active_plan(self) -> GaitPlan:
        """The newest feasible plan: what plays and what may be sent to servos."""
        return self._active

    def subscribe(self, listener: Listener) -> Callable[[], None]:
        with self._lock:
            self._listeners.append(listener)

        def unsubscribe() -> None:
            with self._lock:
                if listener in self._listeners:
                    self._listeners.remove(listener)

        return unsubscribe

    def update(self, source: str = "code", **changes: object) -> GaitPlan:
        """Change some parameters (validated; raises pydantic.ValidationError) and re-plan."""
        with self._lock:
            params = self.params.updated(**changes)
            return self.set_params(params, source=source)

    def set_params(self, params: GaitParams, source: str = "code") -> GaitPlan:
        with self._lock:
            if params == self.params:
                return self._plan
            new_plan = plan(params, self.robot)
            self._plan = new_plan
            if new_plan.feasible:
                self._active = new_plan
            self.version += 1
            change = SessionChange(params, new_plan, self._active, source)
            for listener in list(self._listeners):
                listener(change)
            return new_plan

    def set_robot(self, robot: Robot, source: str = "robot") -> GaitPlan:
        """Switch to ``robot`` (see the module docstring); returns its plan of the current
        parameters. Raises ``StreamError`` while streaming and ``CalibrationError`` for a bad
        servo map of the new robot, changing nothing."""
        with self._lock:
            if robot is self.robot:
                return self._plan
            if self.servo.status().stream.state.value == "streaming":
                raise StreamError(SWITCH_WHILE_STREAMING)
            params = self.params
            if params == start_gait(self.robot):
                params = start_gait(robot)
            new_plan = plan(params, robot)
            try:
                self.servo.set_robot(robot, robot.urdf_path.parent)
            except StreamError:  # a stream started meanwhile
                raise StreamError(SWITCH_WHILE_STREAMING) from None
            self.robot, self.robot_dir = robot, robot.urdf_path.parent
            if self._tuning is not None:  # the next tuning is for the new robot
                self._tuning.robot = robot
            self._plan, self._active = new_plan, _playable(new_plan)
            self.version += 1
            change = SessionChange(params, new_plan, self._active, source)
            for listener in list(self._listeners):
                listener(change)
            return new_plan

    def upload(self, cycles: int | None = 1) -> StreamStatus:
        """Stream the current plan ``cycles`` times (None: until stopped), after validation.

        Raises ``PlanRefusedError`` (naming the frame and joint) for an infeasible plan or a
        pulse outside the calibration, and ``StreamError`` when not connected or busy.
        """
        return self.servo.upload(self.plan, cycles)

    def stop(self, relax: bool = False) -> StreamStatus:
        """Emergency stop of any stream; ends within one keyframe interval."""
        return self.servo.stop(relax=relax)

    @property
    def tuning(self) -> TuningManager:
        """The session's tuning (the Tune panel and the API share it); Optuna loads on first use."""
        with self._lock:
            if self._tuning is None:
                from app.tuning.tuner import TuningManager

                self._tuning = TuningManager(self.robot)
            return self._tuning

    @property
    def loaded_tuning(self) -> TuningManager | None:
        """``tuning`` if it has been used, else None (without loading Optuna)."""
        return self._tuning

    def reset(self, source: str = "reset") -> GaitPlan:
        """Back to the robot's default gait (the built-in robot's: the paper's experiment)."""
        return self.set_params(start_gait(self.robot), source=source)


def start_gait(robot: Robot) -> GaitParams:
    """What a session on ``robot`` starts from: its default gait; for a robot with none (no
    feasible trot) the paper's experiment, whose plan then shows why nothing can be sent."""
    try:
        return robot_default_gait(robot)
    except DefaultGaitError:
        return GaitParams()


def _playable(first: GaitPlan) -> GaitPlan:
    """The plan to play when ``first`` is the newest: itself if feasible, else the robot's
    default gait. A session always has a plan to play; on a robot without a feasible default
    it is ``first``, and nothing can be sent."""
    if first.feasible:
        return first
    default = plan(start_gait(first.robot), first.robot)
    return default if default.feasible else first
