"""``trotter serve`` (the default command): the gait designer and the REST API.

The designer's page is announced as soon as it is served; the API (FastAPI) loads next and its
line follows once it listens, then the robot's meshes (trimesh) and the panels. SIGTERM, at any
moment, stops it cleanly with code 0 (docs/signals.md).
"""

from __future__ import annotations

import argparse
import contextlib
import ipaddress
import socket
from typing import TYPE_CHECKING

from app.cli.common import (
    Command,
    Terminated,
    UserError,
    add_gait_arguments,
    gait_params_from_args,
    raise_if_interrupted,
    robot_from_args,
    wait_for_sigterm,
)

if TYPE_CHECKING:
    from app.access.settings import ApiSettings
    from app.api.server import ApiServer
    from app.runtime.session import Session
    from app.servo.controller import LinkChoice
    from app.ui.designer import Designer


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_gait_arguments(parser)
    parser.add_argument(
        "--host",
        default="127.0.0.1",
        help="address both servers bind: 127.0.0.1 is this machine only, 0.0.0.0 every network",
    )
    parser.add_argument("--port", type=int, default=8080, help="designer port")
    parser.add_argument("--api-port", type=int, default=8000, help="REST API port")
    parser.add_argument(
        "--token", help="bearer token for changes through the API (default: generated off loopback)"
    )
    parser.add_argument(
        "--allow-remote-hardware",
        action="store_true",
        help="let browsers on other machines connect a real serial servo controller",
    )
    parser.add_argument(
        "--allow-network-ports",
        action="store_true",
        help="let the designer and the API open socket:// and rfc2217:// ports on other hosts "
        "(default: loopback only; see docs/network.md)",
    )
    parser.add_argument(
        "--realtime",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="run the playback, websocket and servo stream threads under real-time scheduling "
        "(Linux; root, CAP_SYS_NICE or an rtprio limit; default: on, where permitted)",
    )
    parser.add_argument(
        "--paused",
        action="store_true",
        help="open the preview paused (Play starts it): without a GPU the browser draws the "
        "moving robot in software, at about a CPU core",
    )
    parser.add_argument(
        "--no-environment-light",
        action="store_true",
        help="light the 3D view without its HDRI environment map (metal parts then look dark): "
        "without a GPU the browser spends several seconds preparing it at each page load",
    )
    add_link_choice_arguments(parser)


def add_link_choice_arguments(parser: argparse.ArgumentParser) -> None:
    """The link the Servo link panel offers first: it connects only when the user clicks Connect."""
    from app.cli.servo import add_pca9685_arguments
    from app.servo.controller import BACKEND_KINDS, DEFAULT_BAUD

    group = parser.add_argument_group(
        "servo link",
        "preselect the Servo link panel's backend and its settings (Connect is a click)",
    )
    group.add_argument("--backend", choices=BACKEND_KINDS, default="sim", help="the backend")
    group.add_argument("--servo-port", help="serial backends: device, COM port or pyserial URL")
    group.add_argument("--baud", type=int, default=DEFAULT_BAUD, help="serial: baud (bit/s)")
    add_pca9685_arguments(group)


def link_choice_from_args(args: argparse.Namespace) -> LinkChoice:
    from app.cli.servo import pca9685_settings_from_args
    from app.servo.controller import LinkChoice

    if args.baud <= 0:
        raise UserError(f"--baud {args.baud}: must be positive")
    return LinkChoice(args.backend, args.servo_port, args.baud, pca9685_settings_from_args(args))


# A documentation-only address (RFC 5737): a UDP "connect" to it only asks the routing table
# which local address would be used; nothing is sent and nothing is looked up.
_ROUTE_PROBE = ("192.0.2.1", 9)


def _outward_address() -> str | None:
    """This machine's address on its default route, or None when it has none."""
    with contextlib.suppress(OSError), socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.connect(_ROUTE_PROBE)
        address = probe.getsockname()[0]
        if not ipaddress.ip_address(address).is_loopback:
            return address
    return None


def _url(host: str, port: int) -> str:
    with contextlib.suppress(ValueError):
        if ipaddress.ip_address(host).version == 6:
            return f"http://[{host}]:{port}"
    return f"http://{host}:{port}"


def browser_urls(host: str, port: int) -> list[str]:
    """Addresses a browser can open for a server bound to ``host``, this machine's first.

    A wildcard bind (0.0.0.0, ::) is not an address to open: it becomes 127.0.0.1, then this
    machine's name and its address on the default route, for other machines. None of these
    needs a DNS lookup, so printing them never hangs.
    """
    if host not in ("0.0.0.0", "::", ""):
        return [_url(host, port)]
    urls = [_url("127.0.0.1", port)]
    for other in (socket.gethostname(), _outward_address()):
        if other and _url(other, port) not in urls and other != "localhost":
            urls.append(_url(other, port))
    return urls


def _check_port(flag: str, port: int) -> None:
    if not 0 < port < 65536:
        raise UserError(f"{flag} {port}: must be 1-65535")


def _check_port_free(host: str, port: int, server: str) -> None:
    """Refuse a busy port before the designer is announced: uvicorn binds the API's later, and
    viser would quietly take the next free port instead of the one asked for."""
    try:
        family, kind, proto, _, address = socket.getaddrinfo(
            host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE
        )[0]
        with socket.socket(family, kind, proto) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn does
            probe.bind(address)
    except OSError as exc:
        raise UserError(
            f"the {server} could not listen on {host}:{port}: {exc.strerror or exc}"
        ) from None


MIN_TOKEN_CHARS = 8


def _check_token(token: str | None) -> None:
    """A given token must be one a browser can send and a passer-by cannot guess at once."""
    if token is None:
        return
    if len(token) < MIN_TOKEN_CHARS or any(char.isspace() for char in token):
        raise UserError(
            f"--token must be at least {MIN_TOKEN_CHARS} characters with no spaces "
            "(leave it out to get a generated one)"
        )


def run(args: argparse.Namespace) -> int:
    try:
        return _serve(args)
    except Terminated:  # SIGTERM during start-up: a clean stop too (what started has stopped)
        print("stopping", flush=True)
        return 0


def _serve(args: argparse.Namespace) -> int:
    _check_port("--port", args.port)
    _check_port("--api-port", args.api_port)
    if args.port == args.api_port:
        raise UserError("--port and --api-port must differ")
    _check_token(args.token)
    params = gait_params_from_args(args)  # a mistake is refused before the servers load
    link_choice = link_choice_from_args(args)
    robot = robot_from_args(args)
    _check_port_free(args.host, args.port, "designer")
    _check_port_free(args.host, args.api_port, "API server")

    raise_if_interrupted()
    # Only what serves the page, before it; the API (FastAPI) comes once it is announced, then
    # the robot's meshes (trimesh).
    from app.access.settings import ApiSettings
    from app.model.errors import RobotModelError
    from app.runtime.session import Session
    from app.ui.designer import Designer

    session = Session(robot, params, realtime=args.realtime)
    session.servo.link_choice = link_choice
    settings = ApiSettings.for_host(
        args.host,
        token=args.token,
        port=args.api_port,
        designer_port=args.port,
        allow_remote_hardware=args.allow_remote_hardware,
        allow_network_ports=args.allow_network_ports,
    )
    api: list[ApiServer] = []  # started as soon as the designer's page is served

    def on_listening(port: int) -> None:
        _print_designer_addresses(args.host, port)
        raise_if_interrupted()
        api.append(_start_api(args, session, settings))

    try:  # from here on, however it ends (Ctrl-C, SIGTERM, an error), what started stops
        try:
            designer = Designer(
                session,
                host=args.host,
                port=args.port,
                settings=settings,
                realtime=args.realtime,
                on_listening=on_listening,
                checkpoint=raise_if_interrupted,
                playing=not args.paused,
                environment_map=not args.no_environment_light,
            )
        except OSError as exc:
            raise UserError(
                f"cannot listen on {args.host}:{args.port}: {exc.strerror or exc}"
            ) from None
        except RobotModelError as exc:  # the links or meshes, read once the page is served
            raise UserError(str(exc)) from None
        try:
            raise_if_interrupted()
            _print_the_rest(designer, session)
            wait_for_sigterm()
        except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (common.Terminated)
            print("stopping", flush=True)
        finally:
            designer.stop()
    finally:
        for server in api:
            server.stop()
    return 0


def _start_api(args: argparse.Namespace, session: Session, settings: ApiSettings) -> ApiServer:
    """The REST API, listening, and its line printed: it comes up before the designer builds
    its scene and panels (seconds of trimesh), not after them."""
    from app.access.settings import is_loopback
    from app.api import create_app
    from app.api.server import ApiServer

    api = ApiServer(create_app(session, settings), args.host, args.api_port)
    try:
        api.start()
    except OSError as exc:
        raise UserError(str(exc)) from None
    api_url = browser_urls(args.host, api.port)[0]
    print(f"Trotter API:      {api_url}/docs  (landing page {api_url}/)", flush=True)
    if not is_loopback(args.host):
        print(f"  listening beyond this machine; API token: {settings.token}", flush=True)
    return api


def _print_designer_addresses(host: str, port: int) -> None:
    here, *elsewhere = browser_urls(host, port)
    print(f"Trotter designer: open {here} in a browser (Ctrl-C to quit)", flush=True)
    if elsewhere:
        print(f"  from other machines: {', '.join(elsewhere)}", flush=True)


def _print_the_rest(designer: Designer, session: Session) -> None:
    print(f"  {session.plan.summary()}", flush=True)
    print(f"  timing: {designer.realtime_summary()}", flush=True)


COMMANDS = (Command("serve", "open the gait designer (the default)", add_arguments, run),)
