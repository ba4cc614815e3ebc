"""Shared pieces of the driver tests: configs, free ports, fakes running in threads.

Imported by name (pytest puts this folder on sys.path; the tests are not a package).
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import can
from seatctl_children import free_udp_port

from drivers.can import CanBackend
from drivers.fakes.can_board import FakeCanBoard
from drivers.fakes.far_end import EventLog, FarEnd
from drivers.fakes.serial_board import FakeSerialBoard
from drivers.fakes.target import FakeTarget
from drivers.serial_board import SerialBackend
from drivers.udp import UdpBackend
from hal import Backend
from seatctl.config import Config, load_config
from seatctl.runtime.backends import context_for

HERE = Path(__file__).parent
HOST_WRITER = HERE / "host_writer.py"
REPO = HERE.parent.parent
PYTHON = sys.executable

#: Scheduling slack allowed on top of the 50 ms heartbeat and one fake tick: a shared
#: 2-core VM can hold a runnable thread off the CPU for tens of ms. The measured values
#: are printed; the assertion only guards against a heartbeat that does not work.
HEARTBEAT_SLACK_S = 0.040

TRANSPORTS = ("udp", "can", "serial")


def rig_config(*overrides: str) -> Config:
    """The packaged defaults (the paper's seat) with ``overrides``."""
    return load_config(None, list(overrides))


class Link:
    """A fake far end running in a thread and a host backend talking to it."""

    def __init__(self, kind: str, fake: Any, backend: Backend, far: FarEnd) -> None:
        self.kind = kind
        self.fake = fake
        self.backend = backend
        self.far = far

    @property
    def log(self) -> EventLog:
        return self.far.log

    def loop(self, duration_s: float, current_a: float, timeout_s: float = 0.005) -> int:
        """Closed loop for ``duration_s``: read, write ``current_a``; returns samples read."""
        import time

        n = 0
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            sample = self.backend.sensors.read(timeout_s)
            if sample is not None:
                n += 1
                self.backend.current.write(current_a)
        return n


@contextmanager
def running_link(kind: str, *overrides: str, channel: str = "drv-test") -> Iterator[Link]:
    """Start the fake of ``kind`` in a thread, open a backend against it; stop both after."""
    log = EventLog()
    base = ("runtime.pacing=input", *overrides)
    fake: Any
    backend: Backend
    extra_close = None
    if kind == "udp":
        host_port, target_port = free_udp_port(), free_udp_port()
        config = rig_config(*base, f"backend.udp.bind=127.0.0.1:{host_port}",
                            f"backend.udp.peer=127.0.0.1:{target_port}")  # fmt: skip
        fake = FakeTarget(
            context_for(FakeTarget, config),
            ("127.0.0.1", target_port),
            ("127.0.0.1", host_port),
            log,
        )
        backend = UdpBackend.from_context(context_for(UdpBackend, config))
    elif kind == "can":
        config = rig_config(*base, "backend.can.interface=virtual",
                            f"backend.can.channel={channel}")  # fmt: skip
        board_bus = can.Bus(interface="virtual", channel=channel)
        fake = FakeCanBoard(context_for(FakeCanBoard, config), board_bus, log)
        backend = CanBackend.from_context(context_for(CanBackend, config))
        extra_close = board_bus.shutdown
    elif kind == "serial":
        config = rig_config(*base)
        fake = FakeSerialBoard(context_for(FakeSerialBoard, config), log)
        config = rig_config(*base, f"backend.serial.port={fake.port_path}")
        backend = SerialBackend.from_context(context_for(SerialBackend, config))
    else:  # pragma: no cover
        raise ValueError(kind)
    fake.start()
    backend.open()
    try:
        yield Link(kind, fake, backend, fake.far)
    finally:
        backend.close()
        fake.stop()
        if extra_close is not None:
            extra_close()
