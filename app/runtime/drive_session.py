"""Live driving of the session's robot: the command, the online planner, the drive stream.

``DriveSession`` (``Session.drive``) holds the velocity command and, while driving, streams one
keyframe of ``app.planning.drive_planner.OnlinePlanner`` every keyframe interval through the servo
controller's live stream (``ServoController.start_live``: the upload's absolute-deadline timing
and its stop). Each keyframe is checked twice before it goes out: by the planner (reach, joint
limits, the servo's speed from the last keyframe, support, and the calibrated pulse range, so
an infeasible command is clipped rather than sent), and by ``PulseFrames``, the only thing the
streamer sends. A keyframe no command can make feasible ends the stream with a refusal naming
the frame and joint; the servos hold the last keyframe sent.

- ``start()`` stands the robot (the first keyframe is the stand) and walks the command;
  ``stop()`` ramps to a stand with four feet down, then ends the stream. The emergency stop
  (``Session.stop``, ``/api/servo-link/stop``) ends it at once, as it ends an upload.
- Dead-man: the command holds for ``DEADMAN_S`` after the last ``set_command`` or ``touch``;
  after that the robot ramps down to a stand and keeps standing (the stream runs on) until a
  command comes. A dropped link ends the stream as it ends an upload (state ``error``).
- ``subscribe(listener)``: every keyframe sent, as a ``DriveFrame``, delivered from a thread of
  its own so that no listener can delay the stream.

The robot and gait parameters (period, duty, swing and body height, keyframes, knees) are the
session's when ``start()`` is called; the command's gait replaces the gait.
"""

from __future__ import annotations

import contextlib
import queue
import threading
import time
from collections.abc import Callable

import numpy as np
from pydantic import BaseModel, Field

from app.model.geometry import Robot
from app.planning.drive_planner import (
    DriveCommand,
    DriveFrame,
    DriveLimits,
    DriveRefusedError,
    OnlinePlanner,
)
from app.planning.gait import GaitParams
from app.servo.calibration import PlanRefusedError, PulseFrames, ServoMap, check_pulses
from app.servo.controller import ServoController
from app.servo.streamer import StreamState

DEADMAN_S = 0.5
FrameListener = Callable[[DriveFrame], None]
_POSE_REFUSAL = "refused before sending: pose, "


class DriveBody(BaseModel):
    """The driven body in the world frame (where the drive started: x forward, z up)."""

    x_m: float = 0.0
    y_m: float = 0.0
    yaw_rad: float = 0.0
    height_m: float = 0.0


class DriveStatus(BaseModel):
    """What a driver sees: poll it or follow it on ``/api/drive/ws``."""

    active: bool = Field(description="The drive stream is running")
    stopping: bool = Field(description="Stop was asked: ramping down to a stand, then ending")
    command: DriveCommand = Field(description="The command as last set")
    commanded: DriveCommand = Field(description="The ramped and clipped command walked now")
    clipped: str | None = Field(description="Why the command is cut back now, or null")
    standing: bool = Field(description="Four feet down under the hips, not walking")
    gait: str = Field(description="The gait walked now")
    pending_gait: str | None = Field(description="The gait taken at the next stand")
    body_pose: DriveBody
    frames_sent: int
    keyframe_interval_s: float | None
    last_command_age_s: float | None = Field(description="Since the last command or ping (s)")
    deadman_s: float = Field(DEADMAN_S, description="No command for this long: ramp to a stand")
    deadman_tripped: bool
    error: str | None = Field(description="How the last drive stream ended, if not by a stop")


def calibration_check(servo_map: ServoMap) -> Callable[[np.ndarray], tuple[str | None, str] | None]:
    """The planner's ``accept`` check: every pulse inside ``servo_map``'s calibrated range."""

    def accept(angles_rad: np.ndarray) -> tuple[str | None, str] | None:
        pulses = servo_map.angles_to_pulses(angles_rad)
        try:
            check_pulses(pulses, servo_map, single_pose=True)
        except PlanRefusedError as exc:
            detail = str(exc).removeprefix(_POSE_REFUSAL)
            detail = detail.removeprefix(f"joint {exc.joint}: ") if exc.joint else detail
            return exc.joint, detail
        return None

    return accept


class DriveSession:
    """See the module docstring. Every method may be called from any thread."""

    def __init__(
        self,
        servo: ServoController,
        current: Callable[[], tuple[Robot, GaitParams]],
        limits: DriveLimits | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.servo = servo
        self._current = current
        self.limits = limits or DriveLimits()
        self._clock = clock
        self._lock = threading.RLock()
        self._command = DriveCommand()
        self._touched_at: float | None = None
        self._planner: OnlinePlanner | None = None
        self._last: DriveFrame | None = None
        self._stopping = False
        self._ending = False
        self._error: str | None = None
        self._listeners: list[FrameListener] = []
        self._frames: queue.Queue[DriveFrame] = queue.Queue(maxsize=256)
        self._dispatcher: threading.Thread | None = None

    # --- commands -----------------------------------------------------------------------------

    def set_command(self, command: DriveCommand) -> DriveStatus:
        """Walk ``command`` from now on (also refreshes the dead-man)."""
        with self._lock:
            self._command = command
            self._touched_at = self._clock()
            if command.moving:
                self._stopping = False
        return self.status()

    def touch(self) -> None:
        """Keep the current command (the dead-man) without changing it."""
        with self._lock:
            self._touched_at = self._clock()

    def start(self) -> DriveStatus:
        """Stand, then walk the command, streaming to the connected servo controller. Raises
        ``StreamError`` (not connected, an upload streaming) or ``PlanRefusedError`` (the robot
        cannot stand or walk this gait with these settings, naming the joint)."""
        with self._lock:
            if self.active:
                self._stopping = False
                self._touched_at = self._clock()
                return self.status()
            robot, params = self._current()
            servo_map = self.servo.servo_map
            try:
                planner = OnlinePlanner(
                    robot, params, self.limits, calibration_check(servo_map), self._command.gait
                )
            except DriveRefusedError as exc:
                raise _as_refusal(exc) from None
            self._planner, self._servo_map = planner, servo_map
            self._last, self._error = None, None
            self._stopping = self._ending = False
            self._touched_at = self._clock()
            self.servo.start_live(self._next_frame, planner.interval_s)
        return self.status()

    def stop(self) -> DriveStatus:
        """Ramp down to a stand with four feet down, then end the stream (the servos hold the
        stand). The emergency stop is ``ServoController.stop``."""
        with self._lock:
            if self.active:
                self._stopping = True
        return self.status()

    def subscribe(self, listener: FrameListener) -> Callable[[], None]:
        """Call ``listener(frame)`` for every keyframe sent; returns the unsubscribe."""
        with self._lock:
            self._listeners.append(listener)
            if self._dispatcher is None:
                self._dispatcher = threading.Thread(
                    target=self._dispatch, name="trotter-drive-frames", daemon=True
                )
                self._dispatcher.start()

        def unsubscribe() -> None:
            with self._lock:
                if listener in self._listeners:
                    self._listeners.remove(listener)

        return unsubscribe

    # --- queries ------------------------------------------------------------------------------

    @property
    def active(self) -> bool:
        return self.servo.live_source == self._next_frame

    @property
    def last_frame(self) -> DriveFrame | None:
        return self._last

    def status(self) -> DriveStatus:
        with self._lock:
            command, last, planner = self._command, self._last, self._planner
            touched, stopping, error = self._touched_at, self._stopping, self._error
        active = self.active
        stream = self.servo.status().stream
        if (
            error is None
            and not active
            and planner is not None
            and stream.state is StreamState.ERROR
        ):
            error = stream.error  # the link dropped
        age = None if touched is None else max(0.0, self._clock() - touched)
        pose = DriveBody() if last is None else DriveBody(**last.body_pose._asdict())
        return DriveStatus(
            active=active,
            stopping=stopping and active,
            command=command,
            commanded=command.with_velocity(np.zeros(3)) if last is None else last.commanded,
            clipped=None if last is None else last.clipped,
            standing=True if last is None else last.standing,
            gait=command.gait if last is None else last.gait,
            pending_gait=None if last is None else last.pending_gait,
            body_pose=pose,
            frames_sent=0 if last is None else last.index,
            keyframe_interval_s=None if planner is None else planner.interval_s,
            last_command_age_s=age,
            deadman_tripped=active and age is not None and age > DEADMAN_S,
            error=error,
        )

    # --- the stream thread ----------------------------------------------------------------------

    def _next_frame(self) -> PulseFrames | None:
        """The drive stream's source: the next keyframe, validated, or None to end."""
        with self._lock:
            planner, command = self._planner, self._command
            if planner is None or self._ending:
                return None
            touched = self._touched_at
            dead = touched is None or self._clock() - touched > DEADMAN_S
            if self._stopping or dead:
                command = command.with_velocity(np.zeros(3))
        try:
            frame = planner.step(command)
        except DriveRefusedError as exc:
            refusal = _as_refusal(exc)
            with self._lock:
                self._error = str(refusal)
            raise refusal from None
        pulses = self._servo_map.angles_to_pulses(frame.joint_angles_rad)
        try:
            table = PulseFrames(pulses[None], planner.interval_s, self._servo_map)
        except PlanRefusedError as exc:
            where = f"refused before sending: drive frame {frame.index} (t={frame.time_s:.3f} s)"
            refusal = PlanRefusedError(
                str(exc).replace("refused before sending: frame 0", where), frame.index, exc.joint
            )
            with self._lock:
                self._error = str(refusal)
            raise refusal from None
        with self._lock:
            self._last = frame
            if self._stopping and frame.standing:
                self._ending = True
            if self._listeners:
                with contextlib.suppress(queue.Full):
                    self._frames.put_nowait(frame)
        return table

    def _dispatch(self) -> None:
        while True:
            frame = self._frames.get()
            with self._lock:
                listeners = list(self._listeners)
            for listener in listeners:
                with contextlib.suppress(Exception):  # a listener's bug must not stop the rest
                    listener(frame)


def _as_refusal(exc: DriveRefusedError) -> PlanRefusedError:
    return PlanRefusedError(str(exc), exc.frame, exc.joint, exc.leg)
