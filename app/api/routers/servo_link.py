"""Servo-link routes: the link's status, connect, upload, stop, relax, and the serial ports.

They live under ``/api/servo-link``; the first names, under ``/api/robot`` (``LEGACY_PREFIX``),
stay as aliases that scripts may depend on, out of the schema.

Every numeric input is bounded so that no call can tie up the planner or the stream: the baud
rate is one of the standard rates, the wait after opening a port is at most
``MAX_WAIT_AFTER_OPEN_S``, an upload plays 1 to ``MAX_CYCLES`` cycles (or null: until stopped)
and its keyframes must be at least ``MIN_KEYFRAME_INTERVAL_S`` apart.

Errors (``detail`` is one line):

- 401: no or a wrong bearer token, on a server with one (off loopback); 403: a real servo
  controller on a server off loopback without ``--allow-remote-hardware``, a ``socket://`` or
  ``rfc2217://`` port beyond loopback without ``--allow-network-ports`` (``app.access.ports``),
  or a change sent by a web page of another site (``app.api.app``); 413: a body over the size
  limit.
  Stop and relax get neither 401 nor 403: they cannot move a servo, and an emergency stop
  must never be refused (``EMERGENCY_PATHS``).
- 409: the request conflicts with the link's state: not connected, streaming (stop first), the
  robot folder's servo map for that controller is not valid (naming the joint and field), or
  the current plan is refused (infeasible, a pulse outside the calibration, keyframes too
  close); a refusal also carries ``frame`` and ``joint`` when it names them.
- 422: a malformed body (field-level, from pydantic).
- 502: the device failed: the port cannot be opened, or it failed while relaxing.

A connect that fails keeps the link there was (it opens the new one first), except when it
reopens the same device, which must be closed first; ``last_error`` says which.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, HTTPException, status
from fastapi.responses import JSONResponse
from fastapi.routing import APIRoute
from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator

from app.access.ports import serial_port_refusal
from app.api.deps import (
    CHANGE_RESPONSES,
    OPEN_RESPONSES,
    SessionDep,
    SettingsDep,
    error,
    remote_hardware_refusal,
    require_token,
)
from app.runtime.session import Session
from app.servo.backends import BackendError, list_ports
from app.servo.calibration import CalibrationError, PlanRefusedError
from app.servo.controller import (
    BACKEND_KINDS,
    DEFAULT_BAUD,
    SERIAL_KINDS,
    keyframe_rate_refusal,
)
from app.servo.pca9685 import DEFAULT_ADDRESS
from app.servo.pca9685_backend import DEFAULT_BUS, MAX_BUS, Pca9685Settings, address_refusal
from app.servo.pca9685_counts import DEFAULT_FREQUENCY_HZ, prescale_for
from app.servo.protocols import ProtocolError
from app.servo.streamer import StreamError, StreamState

STANDARD_BAUD_RATES = (
    9600, 19200, 38400, 57600, 115200, 230400, 250000, 460800, 500000, 921600, 1000000,
)  # fmt: skip
MAX_WAIT_AFTER_OPEN_S = 3.0  # an Arduino-style board that resets on DTR boots in about 2 s
MAX_CYCLES = 1000
MAX_PORT_CHARS = 256
MAX_GPIO_LINE = 1023

# Literals built from the tuples at run time: mypy reads these two aliases as Any.
BackendKind = Literal[BACKEND_KINDS]  # type: ignore[valid-type]
BaudRate = Literal[STANDARD_BAUD_RATES]  # type: ignore[valid-type]

PREFIX = "/api/servo-link"
LEGACY_PREFIX = "/api/robot"

router = APIRouter(prefix="/api", tags=["servo link"])


class ConnectRequest(BaseModel):
    """Which servo controller to talk to."""

    model_config = ConfigDict(extra="forbid", strict=True)

    backend: BackendKind = Field(
        "sim",
        description="sim: the built-in virtual controller; ssc32, maestro, lx16a: serial; "
        "pca9685: a PCA9685 on a Linux I2C bus",
    )
    port: str | None = Field(
        None,
        validate_default=True,
        min_length=1,
        max_length=MAX_PORT_CHARS,
        description="Serial device (/dev/ttyUSB0, COM3), loop://, or socket:// or rfc2217:// to a "
        "loopback address (any host with --allow-network-ports); spy:// of one, without file=",
    )
    baud: BaudRate = Field(DEFAULT_BAUD, description="Baud rate (bit/s)")
    wait_after_open_s: float = Field(
        0.0,
        ge=0.0,
        le=MAX_WAIT_AFTER_OPEN_S,
        allow_inf_nan=False,
        description="Wait after opening the port, for boards that reset on connect (s)",
    )

    i2c_bus: int = Field(
        DEFAULT_BUS, ge=0, le=MAX_BUS, description="pca9685: the I2C bus number (/dev/i2c-N)"
    )
    i2c_address: int = Field(
        DEFAULT_ADDRESS, description="pca9685: the chip's 7-bit I2C address (0x40 = 64)"
    )
    pwm_frequency_hz: float = Field(
        DEFAULT_FREQUENCY_HZ,
        allow_inf_nan=False,
        description="pca9685: the PWM frequency (Hz); 50 for most servos, 60 and others allowed",
    )
    oe_gpio: int | None = Field(
        None,
        ge=0,
        le=MAX_GPIO_LINE,
        description="pca9685: the GPIO line wired to OE (needs the gpiod library); null: none",
    )

    @field_validator("i2c_address")
    @classmethod
    def _pca9685_address(cls, address: int) -> int:
        refusal = address_refusal(address)
        if refusal:
            raise ValueError(refusal)
        return address

    @field_validator("pwm_frequency_hz")
    @classmethod
    def _pca9685_frequency(cls, frequency_hz: float) -> float:
        prescale_for(frequency_hz)  # ValueError: a frequency the chip cannot run
        return frequency_hz

    @field_validator("port")
    @classmethod
    def _device_or_serial_url(cls, port: str | None, info: ValidationInfo) -> str | None:
        if port is None:
            backend = info.data.get("backend", "sim")
            if backend in SERIAL_KINDS:
                raise ValueError(f"backend {backend} needs a port")
            return None
        if any(ch in port for ch in "\0\r\n"):
            raise ValueError("the port must be one line of text")
        # What no server allows is a 422 here; a network host is the route's 403 (its flag).
        refusal = serial_port_refusal(port, allow_network_ports=True)
        if refusal is not None:
            raise ValueError(refusal)
        return port

    def pca9685_settings(self) -> Pca9685Settings:
        return Pca9685Settings(
            self.i2c_bus, self.i2c_address, float(self.pwm_frequency_hz), self.oe_gpio
        )


class UploadRequest(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)

    cycles: Annotated[int, Field(ge=1, le=MAX_CYCLES)] | None = Field(
        1, description=f"Gait cycles to play, 1-{MAX_CYCLES}; null plays until stopped"
    )


class StopRequest(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)

    relax: bool = Field(False, description="Relax every servo once the stream has ended")


class ServoLinkStatus(BaseModel):
    """The servo link: what it is connected to and what the stream is doing."""

    backend: str = Field(description="sim, ssc32, maestro, lx16a or pca9685")
    protocol: str
    port: str | None
    baud: int | None
    pca9685: dict[str, Any] | None = Field(
        None, description="A pca9685 link's I2C settings: bus, address, frequency_hz, oe_gpio"
    )
    pwm_step_us: float | None = Field(
        None, description="A pca9685 link's pulse step (µs): one of its 4096 counts a period"
    )
    description: str
    connected: bool
    streaming: bool
    state: str = Field(description="idle, streaming, stopped, done or error")
    frames_sent: int
    frames_total: int | None = Field(description="null: until stopped")
    current_frame: int | None = Field(description="Index in the cycle of the keyframe sent last")
    last_error: str | None = Field(
        description="The last failed connect (until one succeeds), else how the stream ended"
    )
    hardware_allowed: bool = Field(description="Whether a real servo controller may connect")
    stream: dict[str, Any] = Field(description="The full stream status, with timing figures")


class Refusal(BaseModel):
    """A refused plan: the one-line reason, and where it is when it is one frame, leg or joint
    (the full joint name, ``LF_knee``, as in a plan's problems)."""

    detail: str
    frame: int | None = None
    leg: str | None = None
    joint: str | None = None


class PortInfo(BaseModel):
    device: str
    description: str
    hwid: str


def servo_link_status(session: Session, settings: SettingsDep) -> ServoLinkStatus:
    snapshot = session.servo.status()
    connection, stream = snapshot.connection, snapshot.stream
    return ServoLinkStatus(
        backend=connection.kind,
        protocol=connection.protocol,
        port=connection.port,
        baud=connection.baud,
        pca9685=None if connection.pca9685 is None else connection.pca9685.to_dict(),
        pwm_step_us=connection.step_us,
        description=connection.description,
        connected=connection.connected,
        streaming=stream.state is StreamState.STREAMING,
        state=stream.state.value,
        frames_sent=stream.frames_sent,
        frames_total=stream.frames_total,
        current_frame=stream.current_frame,
        last_error=snapshot.error,
        hardware_allowed=remote_hardware_refusal(settings, "ssc32") is None,
        stream=stream.to_dict(),
    )


def _conflict(exc: Exception) -> HTTPException:
    return HTTPException(status.HTTP_409_CONFLICT, detail=str(exc).splitlines()[0])


def refused_response(exc: PlanRefusedError) -> JSONResponse:
    """409 naming the frame, leg and joint of a refused plan."""
    return JSONResponse(
        {
            "detail": str(exc).splitlines()[0],
            "frame": exc.frame,
            "leg": exc.leg,
            "joint": exc.joint,
        },
        status_code=status.HTTP_409_CONFLICT,
    )


REFUSED: dict[int | str, dict] = {
    409: {"model": Refusal, "description": "Not connected, streaming, or the plan is refused"}
}
_MUTATING = [Depends(require_token)]


@router.get("/servo-link", summary="The servo link: backend, port, stream state, frames sent")
def get_servo_link(session: SessionDep, settings: SettingsDep) -> ServoLinkStatus:
    return servo_link_status(session, settings)


@router.post(
    "/servo-link/connect",
    summary="Connect a servo controller (then closes the previous one; a failure keeps it)",
    dependencies=_MUTATING,
    responses={
        **CHANGE_RESPONSES,
        403: error(
            "Sent by another site, real hardware on a server off loopback without "
            "--allow-remote-hardware, or a network port without --allow-network-ports"
        ),
        409: error("Streaming: stop first, or the servo map for it is not valid"),
        502: error("The port cannot be opened"),
    },
)
def connect(
    session: SessionDep, settings: SettingsDep, request: ConnectRequest | None = None
) -> ServoLinkStatus:
    request = request or ConnectRequest()
    refusal = remote_hardware_refusal(settings, request.backend)
    if refusal is None and request.port is not None:
        refusal = serial_port_refusal(request.port, settings.allow_network_ports)
    if refusal is not None:
        raise HTTPException(status.HTTP_403_FORBIDDEN, detail=refusal)
    try:
        session.servo.connect(
            request.backend,
            request.port,
            request.baud,
            wait_after_open_s=request.wait_after_open_s,
            pca9685=request.pca9685_settings() if request.backend == "pca9685" else None,
        )
    except (StreamError, CalibrationError) as exc:
        raise _conflict(exc) from None
    except BackendError as exc:
        raise HTTPException(status.HTTP_502_BAD_GATEWAY, detail=str(exc)) from None
    return servo_link_status(session, settings)


@router.post(
    "/servo-link/upload",
    summary="Stream the current plan (validated first: nothing unchecked is sent)",
    dependencies=_MUTATING,
    responses={**CHANGE_RESPONSES, **REFUSED},
)
def upload(
    session: SessionDep, settings: SettingsDep, request: UploadRequest | None = None
) -> ServoLinkStatus:
    request = request or UploadRequest()
    plan = session.plan  # validated and sent as this one object, whatever changes meanwhile
    refusal = keyframe_rate_refusal(plan)
    if refusal is not None:
        raise HTTPException(status.HTTP_409_CONFLICT, detail=refusal)
    try:
        session.servo.upload(plan, request.cycles)
    except PlanRefusedError as exc:
        return refused_response(exc)  # type: ignore[return-value]
    except StreamError as exc:
        raise _conflict(exc) from None
    return servo_link_status(session, settings)


@router.post(
    "/servo-link/stop",
    summary="Emergency stop: ends the stream within one keyframe interval (no token needed)",
    responses=OPEN_RESPONSES,
)
def stop(
    session: SessionDep, settings: SettingsDep, request: StopRequest | None = None
) -> ServoLinkStatus:
    request = request or StopRequest()
    session.stop(relax=request.relax)
    return servo_link_status(session, settings)


@router.post(
    "/servo-link/relax",
    summary="Stop any stream and relax every servo (they go limp; no token needed)",
    responses={**OPEN_RESPONSES, 409: error("Not connected"), 502: error("Device error")},
)
def relax(session: SessionDep, settings: SettingsDep) -> ServoLinkStatus:
    session.stop()
    try:
        session.servo.relax()
    except ProtocolError as exc:  # a map whose channel this controller cannot address
        raise HTTPException(status.HTTP_409_CONFLICT, detail=str(exc).splitlines()[0]) from None
    except StreamError as exc:
        message = str(exc).splitlines()[0]
        code = 502 if message.startswith("device error") else status.HTTP_409_CONFLICT
        raise HTTPException(code, detail=message) from None
    return servo_link_status(session, settings)


@router.get("/ports", summary="The serial ports this machine can see", tags=["servo link"])
def get_ports() -> list[PortInfo]:
    return [PortInfo(**port.to_dict()) for port in list_ports()]


def _legacy_router() -> APIRouter:
    """The same routes under ``LEGACY_PREFIX``, hidden from the schema."""
    legacy = APIRouter(include_in_schema=False)
    for route in router.routes:
        if isinstance(route, APIRoute) and route.path.startswith(PREFIX):
            legacy.add_api_route(
                LEGACY_PREFIX + route.path.removeprefix(PREFIX),
                route.endpoint,
                methods=sorted(route.methods or ()),
                dependencies=route.dependencies,
                response_model=route.response_model,
                status_code=route.status_code,
                responses=route.responses,
            )
    return legacy


legacy_router = _legacy_router()
