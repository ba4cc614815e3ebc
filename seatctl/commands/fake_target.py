"""``seatctl fake-target``: a Speedgoat-style target on UDP running the simulated seat.

For commissioning without hardware and for tests (docs/design.md 10, fakes): run it, then
``seatctl run --backend udp`` against it. What it applied is written as JSON lines (to
``--status-file`` or stdout): each change of applied current with its monotonic
timestamp, heartbeat timeouts, and a final ``summary``. SIGTERM and SIGINT end it with the
summary written. With ``backend.udp.auth_key_file`` in the config (the same config, and
so the same key file, as the daemon's) the link is authenticated both ways.

The target itself is a driver's (:class:`hal.FakePeer` registered as ``udp``): this
command finds it through the registry, as the daemon finds its backend, and hands it the
settings and the seat model; it never imports ``drivers``.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
from types import FrameType
from typing import IO, Any, cast

from hal import HalError
from hal.registry import fake_peer_class
from seatctl.commands.common import add_config_options, config_from_args
from seatctl.commands.status_file import StatusStream, open_status_file
from seatctl.errors import SeatctlError, UsageError
from seatctl.runtime.backends import context_for

#: The transport whose far end this command fakes.
TRANSPORT = "udp"


def register(sub: Any) -> None:
    """Add the ``fake-target`` subcommand to the CLI's subparsers."""
    parser = sub.add_parser(
        "fake-target",
        help="run a fake Speedgoat target (simulated seat behind the UDP protocol)",
        description="Pace at 1 kHz sending sensor packets of the simulated seat to the host "
        "and applying the newest valid command packet; 0 A after 50 ms without a command.",
    )
    parser.add_argument(
        "--bind",
        metavar="HOST:PORT",
        default=None,
        help="address to listen on (default: backend.udp.peer)",
    )
    parser.add_argument(
        "--peer",
        metavar="HOST:PORT",
        default=None,
        help="the host daemon (default: backend.udp.bind)",
    )
    parser.add_argument(
        "--duration",
        metavar="S",
        type=float,
        default=None,
        help="stop after S seconds (default: until SIGTERM/SIGINT)",
    )
    parser.add_argument(
        "--status-file",
        metavar="FILE",
        default=None,
        help="write the JSON-lines log here (default: stdout)",
    )
    parser.add_argument(
        "--thermal-at",
        metavar="S",
        type=float,
        default=None,
        help="raise the amplifier thermal flag S seconds in (a drill)",
    )
    add_config_options(parser, json_flag=False)
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Run the fake target the arguments describe until its duration ends or a signal."""
    config = config_from_args(args)
    if args.duration is not None and not args.duration > 0:
        raise UsageError(f"--duration must be positive, got {args.duration}")
    if args.thermal_at is not None and not (
        math.isfinite(args.thermal_at) and args.thermal_at >= 0.0
    ):
        raise UsageError(f"--thermal-at must be a time >= 0 s, got {args.thermal_at}")
    try:
        peer_class = fake_peer_class(TRANSPORT)
    except HalError as exc:
        raise SeatctlError(str(exc)) from exc
    context = context_for(peer_class, config)
    stream: IO[str] = sys.stdout
    status: StatusStream | None = None
    if args.status_file:
        status = StatusStream(open_status_file(args.status_file), args.status_file, _no_op)
        stream = cast(IO[str], status)
    try:
        # The peer names the option or key of an address or key file it cannot use.
        target = peer_class.from_context(
            context, stream, bind=args.bind, peer=args.peer, thermal_at_s=args.thermal_at
        )
    except HalError as exc:
        if stream is not sys.stdout:
            stream.close()
        raise UsageError(str(exc)) from exc
    if status is not None:
        # A status file that stops taking lines stops the target: its log is the record
        # of what was applied, and a target that cannot keep it must not go on unseen.
        status.on_failure = target.on_log_failure

    def _stop(signum: int, frame: FrameType | None) -> None:
        target.request_stop()

    previous = {sig: signal.signal(sig, _stop) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        try:
            target.open()
        except (OSError, HalError) as exc:
            raise SeatctlError(f"fake-target cannot open its link: {exc}") from exc
        rt = config.runtime
        if rt.rt_priority or rt.cpu >= 0:
            # The same knobs as the daemon: a target that misses its deadlines on a busy
            # machine makes the host's loop look worse than it is.
            from seatctl.runtime.log import get_logger
            from seatctl.runtime.realtime import apply_realtime

            apply_realtime(rt.rt_priority, rt.cpu, False, get_logger("seatctl.fake_target"))
        print(f"seatctl fake-target: {target.description}", file=sys.stderr, flush=True)
        target.run(args.duration)
    finally:
        target.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if stream is not sys.stdout:
            stream.close()
    if status is not None:
        status.check()
    return 0


def _no_op() -> None:
    pass
