"""The OPA549 power amplifier as a driver over a transport (DESIGN.md 10, ``opa549``).

The OPA549 is wired as a voltage-controlled current source: its input voltage sets the
coil current through a sense resistor, I = g_m (V_in - V_offset), with g_m the
transconductance [A/V] of the stage. Its E/S pin is both the enable input (pulled low it
shuts the output stage off) and the thermal-shutdown flag (the device pulls it low when
the die overheats). Whatever link carries the input voltage and the E/S line to the rig
(the Speedgoat's analog out in the UDP command, the CAN board's setpoint frame, the
serial DAC board's frame), the same rules apply, so they live here once:

- amps -> input volts by the configured transconductance and offset, clipped to the
  DAC's +/- ``v_max``;
- E/S follows :meth:`AmplifierPort.enable` / :meth:`AmplifierPort.safe`;
- a thermal flag read back forces 0 A and E/S low on the very next write, is reported
  through :meth:`AmplifierPort.status` (the host watchdog trips on it within one tick),
  and is logged on each edge. While it is set, nothing but 0 A leaves this port; once it
  clears, the port follows the host's commands again (the host watchdog's own latch
  decides when current may flow again).

The OPA549's own current limit (ILIM) is a coarse backstop only; the software clamp in
the watchdog is the limit. This module repeats a clamp to [0, ``i_max_a``] because a
driver must not trust its caller with a 5 A amplifier.
"""

from __future__ import annotations

import math
from typing import Protocol

import structlog

from hal import AmplifierStatus, CurrentPort, HalError
from seatctl.config import I_MAX_HARD_LIMIT_A, AmplifierConfig

# structlog directly, not seatctl.runtime.log: drivers sit below the runtime; the process
# that loads them has configured structlog (JSON lines or console) before opening a backend.
_log = structlog.get_logger("drivers.opa549")


class OPA549:
    """Conversion between coil current and amplifier input voltage.

    Parameters
    ----------
    config
        ``backend.amplifier``: transconductance [A/V], input offset [V], DAC range [V].
    """

    def __init__(self, config: AmplifierConfig) -> None:
        self.transconductance_a_v = config.transconductance_a_v
        self.offset_v = config.offset_v
        self.v_max = config.v_max

    def input_volts(self, current_a: float) -> float:
        """Input voltage [V] that makes the amplifier drive ``current_a`` [A].

        V_in = V_offset + I / g_m, clipped to [-v_max, v_max] (the DAC cannot go further).
        """
        volts = self.offset_v + current_a / self.transconductance_a_v
        if volts > self.v_max:
            return self.v_max
        if volts < -self.v_max:
            return -self.v_max
        return volts

    def output_current(self, volts: float) -> float:
        """Coil current [A] the amplifier drives for input ``volts`` [V] (the inverse)."""
        return (volts - self.offset_v) * self.transconductance_a_v


class AmplifierLink(Protocol):
    """What carries the amplifier's input voltage and E/S line to the rig.

    Implemented by each transport (UDP command packet, CAN setpoint frame, serial frame).
    Links count and log their own failures; the port decides what a failure means.
    """

    def send_setpoint(self, current_a: float, volts: float, enabled: bool) -> bool:
        """Put ``volts`` on the amplifier input (``current_a`` for links that carry amps).

        Returns False when this setpoint did not leave (a send timeout, a bus error): the
        port then holds the safe state. Raises :class:`hal.HalError` when the link is gone.
        """
        ...


class AmplifierPort(CurrentPort):
    """The :class:`hal.CurrentPort` every hardware backend hands out.

    Parameters
    ----------
    amplifier
        Current <-> voltage conversion.
    link
        The transport.
    i_max_a
        Clamp repeated here (capped at the 2.0 A hard limit).
    """

    def __init__(
        self, amplifier: OPA549, link: AmplifierLink, i_max_a: float = I_MAX_HARD_LIMIT_A
    ) -> None:
        self.amplifier = amplifier
        self.link = link
        self.i_max_a = min(i_max_a, I_MAX_HARD_LIMIT_A)
        self.enabled = False
        self.thermal_fault = False
        self.link_fault = False
        # A dropped frame (as opposed to a lost link) clears with the next delivered one.
        self._fault_is_drop = False
        self.board_fault = False
        self.measured_a = math.nan
        self.last_written_a = 0.0
        self.writes = 0

    @property
    def output_allowed(self) -> bool:
        """E/S is high: enabled by the host and no thermal, board or link fault."""
        return (
            self.enabled and not self.thermal_fault and not self.link_fault and not self.board_fault
        )

    def write(self, current_a: float) -> None:
        """Command ``current_a`` [A]; 0 A while disabled or in thermal shutdown.

        Raises
        ------
        HalError
            From the link when it is gone (the port has marked itself faulted and disabled
            before the error leaves).
        """
        allowed = self.output_allowed
        if not allowed or not math.isfinite(current_a) or current_a <= 0.0:
            amps = 0.0
        else:
            amps = current_a if current_a < self.i_max_a else self.i_max_a
        self.last_written_a = amps
        self.writes += 1
        try:
            delivered = self.link.send_setpoint(amps, self.amplifier.input_volts(amps), allowed)
        except HalError:
            self._fault_is_drop = False
            self.mark_link_fault("link lost")
            raise
        if not delivered:
            # Not an exception: a dropped frame is survivable, and the host's watchdog trips
            # on status().fault within one tick, which is the safe state the rig needs.
            if not self.link_fault:
                self._fault_is_drop = True
            self.mark_link_fault("setpoint not delivered")
        elif self.link_fault and self._fault_is_drop:
            # The link carries frames again; the host watchdog re-arms only after its clean run.
            _log.warning("amplifier_link_recovered")
            self.link_fault = False
            self._fault_is_drop = False

    def enable(self) -> None:
        """Raise E/S (takes effect with the next write; a link fault is cleared here)."""
        self.link_fault = False
        self.enabled = True

    def safe(self) -> None:
        """0 A and E/S low through the link; never raises."""
        self.enabled = False
        self.last_written_a = 0.0
        volts = self.amplifier.input_volts(0.0)
        # Two tries: a full send queue drops one frame, not two in a row. If neither
        # arrives, the far end's 50 ms heartbeat still takes it to 0 A.
        for attempt in range(2):
            try:
                if self.link.send_setpoint(0.0, volts, False):
                    return
                _log.warning("amplifier_safe_not_delivered", attempt=attempt + 1)
            except Exception as exc:  # safe() is called on the way out of every failure
                _log.warning("amplifier_safe_not_delivered", attempt=attempt + 1, error=str(exc))
                return

    def status(self) -> AmplifierStatus:
        """Enable state, thermal and link faults, measured current as last read back."""
        return AmplifierStatus(
            enabled=self.output_allowed,
            thermal_fault=self.thermal_fault,
            fault=self.link_fault or self.board_fault,
            measured_a=self.measured_a,
        )

    def report(self, thermal: bool, measured_a: float = math.nan, fault: bool = False) -> None:
        """Feed back what the far end read from the amplifier (called by the transport).

        A rising thermal flag is logged as an error; the next write then sends 0 A with
        E/S low. ``fault`` is any other fault the board reports (overcurrent, supply) and
        gates the output the same way. Not per-tick logging: only the edges are logged.
        """
        if fault != self.board_fault:
            if fault:
                _log.error("amplifier_board_fault")
            else:
                _log.warning("amplifier_board_fault_cleared")
            self.board_fault = fault
        if thermal != self.thermal_fault:
            if thermal:
                _log.error("amplifier_thermal_shutdown", measured_a=measured_a)
            else:
                _log.warning("amplifier_thermal_cleared")
            self.thermal_fault = thermal
        self.measured_a = measured_a

    def mark_link_fault(self, reason: str) -> None:
        """The link failed: hold 0 A and E/S low until :meth:`enable` is called again."""
        if not self.link_fault:
            _log.error("amplifier_link_fault", reason=reason)
        self.link_fault = True
