"""The OPA549 power amplifier as a driver over a transport (docs/design.md 10, ``opa549``).

The OPA549 is wired as a voltage-controlled current source: its input voltage sets the
coil current through a sense resistor, I = g_m (V_in - V_offset), with g_m the
transconductance [A/V] of the stage. Its E/S pin is both the enable input (pulled low it
shuts the output stage off) and the thermal-shutdown flag (the device pulls it low when
the die overheats). Whatever link carries the input voltage and the E/S line to the rig
(the Speedgoat's analog out in the UDP command, the CAN board's setpoint frame, the
serial DAC board's frame), the same rules apply, so they live here once:

- amps -> input volts by the configured transconductance and offset, clipped to the
  voltages that make a current in [0, ``i_max_a``] and that the far end's DAC
  (``v_min`` .. ``v_max``) can put out; a configuration for which that window does not
  hold 0 A exactly, or cannot reach ``i_max_a``, is refused (:func:`check_stage`, run at
  config load through :meth:`AmplifierSettings.check_host`);
- E/S follows :meth:`AmplifierPort.enable` / :meth:`AmplifierPort.safe`, and is low while
  the host's watchdog holds the safe state (:attr:`AmplifierPort.host_safe`);
- a thermal flag read back forces 0 A and E/S low on the very next write, is reported
  through :meth:`AmplifierPort.status` (the host watchdog trips on it within one tick),
  and is logged on each edge. While it is set, nothing but 0 A leaves this port; once it
  clears, the port follows the host's commands again (the host watchdog's own latch
  decides when current may flow again);
- the far end's status is part of the loop: with none decoded yet, or none for
  ``status_timeout_s`` before the newest sensor sample (a CAN board's status frame that
  went missing while its sensor frames still arrive; on UDP and serial the status rides
  in the sample, and a stream that stops is the watchdog's stale case), the port sends
  0 A with E/S low and reports a fault; a far end that still says its amplifier is off
  (disabled, or holding 0 A after a heartbeat timeout) in a status decoded more than
  ``status_timeout_s`` after this port raised E/S is a fault too. The host watchdog trips
  on ``amplifier`` within a tick of either.

The OPA549's own current limit (ILIM) is a coarse backstop only; the software clamp in
the watchdog is the limit. This module repeats a clamp to [0, ``i_max_a``] because a
driver must not trust its caller with a 5 A amplifier.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Protocol

import structlog

from hal import AmplifierStatus, CurrentPort, HalError, SampleStatus
from hal.limits import I_MAX_HARD_LIMIT_A
from hal.settings import HostLimits, SettingsError, setting, settings_section

# structlog directly, not seatctl.runtime.log: drivers sit below the runtime; the process
# that loads them has configured structlog (JSON lines or console) before opening a backend.
_log = structlog.get_logger("drivers.opa549")

#: How far short of ``i_max_a`` the DAC's top may fall [A]. (0 A itself is exact here: its
#: voltage must be one the DAC can give; the links' 1 mV steps add at most 1 mA, see
#: :data:`TRANSCONDUCTANCE_MAX_A_V`.)
CURRENT_TOLERANCE_A = 1e-3

#: Largest stage transconductance [A/V]: the links carry the input voltage in 1 mV steps,
#: and half a step must move the coil current by at most 1 mA.
TRANSCONDUCTANCE_MAX_A_V = 2.0
#: The OPA549's supply is at most +/-30 V; no input voltage beyond it means anything.
AMPLIFIER_VOLTS_LIMIT_V = 30.0

#: Sample-status bits of a far end whose amplifier is not driving current: E/S low there,
#: or holding 0 A after its heartbeat timed out (the UDP and serial status words).
FAR_END_OFF_BITS = int(SampleStatus.AMPLIFIER_DISABLED | SampleStatus.FAR_END_SAFE)


@settings_section
class AmplifierSettings:
    """``backend.amplifier``: the OPA549 stage behind the far end's DAC (docs/design.md 10).

    Every link backend reads it. At load, :meth:`check_host` refuses a stage whose
    voltages could leave [0, ``watchdog.i_max_a``] (:func:`check_stage`).
    """

    transconductance_a_v: float = setting(
        0.5, lo=0.01, hi=TRANSCONDUCTANCE_MAX_A_V, doc="amps per input volt of the stage"
    )
    offset_v: float = setting(
        0.0,
        lo=-AMPLIFIER_VOLTS_LIMIT_V,
        hi=AMPLIFIER_VOLTS_LIMIT_V,
        doc="input volts at 0 A; within v_min..v_max",
    )
    v_min: float = setting(
        -10.0,
        lo=-AMPLIFIER_VOLTS_LIMIT_V,
        hi=AMPLIFIER_VOLTS_LIMIT_V,
        doc="lowest voltage the far end's DAC can put on the amplifier input",
    )
    v_max: float = setting(
        10.0,
        lo=-AMPLIFIER_VOLTS_LIMIT_V,
        hi=AMPLIFIER_VOLTS_LIMIT_V,
        doc="highest voltage the far end's DAC can put on the amplifier input",
    )
    status_timeout_s: float = setting(
        0.010,
        lo=0.002,
        hi=0.05,
        doc="oldest far-end status accepted, and longest the far end may take to confirm E/S",
    )

    def validate(self, prefix: str) -> None:
        """Refuse an empty DAC range."""
        if not self.v_min < self.v_max:
            raise SettingsError(f"{prefix}.v_min", "must be below v_max", f"< {self.v_max}")

    def check_host(self, prefix: str, limits: HostLimits) -> None:
        """Refuse a stage that cannot hold 0 A or reach the host's current limit."""
        check_stage(self, limits.i_max_a, prefix)


def check_stage(
    config: AmplifierSettings, i_max_a: float, prefix: str = "backend.amplifier"
) -> None:
    """Refuse an amplifier stage whose emitted voltages could leave [0, ``i_max_a``].

    The 0 A voltage (``offset_v``) must be one the far end's DAC can put out, and the DAC's
    top must reach ``i_max_a`` (within :data:`CURRENT_TOLERANCE_A`); the window
    :class:`OPA549` emits into is then [0, ``i_max_a``] by construction, and is checked
    once more here.

    Parameters
    ----------
    config
        ``backend.amplifier``.
    i_max_a
        ``watchdog.i_max_a`` (capped at the 2.0 A hard limit).
    prefix
        Dotted path of the section, for the messages.

    Raises
    ------
    SettingsError
        Naming the key, the range the keys give and the current it makes.
    """
    g, offset = config.transconductance_a_v, config.offset_v
    v_min, v_max = config.v_min, config.v_max
    limit = min(i_max_a, I_MAX_HARD_LIMIT_A)
    dac = f"v_min..v_max = {v_min:g}..{v_max:g} V"
    if not v_min < v_max:
        raise SettingsError(f"{prefix}.v_min", f"the DAC range {dac} is empty", f"< {v_max:g}")
    if not v_min <= offset <= v_max:
        nearest = min(max(offset, v_min), v_max)
        raise SettingsError(
            f"{prefix}.offset_v",
            f"0 A needs {offset:g} V on the amplifier input, outside the DAC's {dac}: the "
            f"nearest voltage it can give, {nearest:g} V, makes "
            f"{g * (nearest - offset):.4g} A at transconductance_a_v = {g:g} A/V",
            f"{v_min:g} to {v_max:g} V, so that 0 A is 0 A",
        )
    top_a = g * (v_max - offset)
    if top_a < limit - CURRENT_TOLERANCE_A:
        raise SettingsError(
            f"{prefix}.v_max",
            f"the DAC's top, {v_max:g} V, makes only {top_a:.4g} A with transconductance_a_v "
            f"= {g:g} A/V and offset_v = {offset:g} V, below watchdog.i_max_a = {limit:g} A",
            f">= {offset + limit / g:.4g} V, or a lower watchdog.i_max_a",
        )
    amp = OPA549(config, i_max_a, check=False)
    lo_a, hi_a = amp.current_range_a()
    if not (lo_a == 0.0 and 0.0 <= hi_a <= limit):  # pragma: no cover - the window's own proof
        raise SettingsError(
            prefix, f"the emitted voltages make {lo_a:.4g}..{hi_a:.4g} A", f"0..{limit:g} A"
        )


class OPA549:
    """Conversion between coil current and amplifier input voltage.

    Parameters
    ----------
    config
        ``backend.amplifier``: transconductance [A/V], input offset [V], the far end's DAC
        range [V], status timeout [s].
    i_max_a
        The current limit (``watchdog.i_max_a``, capped at 2.0 A): no voltage this driver
        emits makes more.
    check
        Refuse a stage that fails :func:`check_stage` (always, except inside it).

    Raises
    ------
    SettingsError
        From :func:`check_stage`.
    """

    def __init__(
        self, config: AmplifierSettings, i_max_a: float = I_MAX_HARD_LIMIT_A, check: bool = True
    ) -> None:
        if check:
            check_stage(config, i_max_a)
        self.transconductance_a_v = config.transconductance_a_v
        self.offset_v = config.offset_v
        self.v_min = config.v_min
        self.v_max = config.v_max
        self.status_timeout_s = config.status_timeout_s
        self.i_max_a = min(max(i_max_a, 0.0), I_MAX_HARD_LIMIT_A)
        # The emit window: from the 0 A voltage (in the DAC's range once checked) to the
        # voltage of i_max_a or the DAC's top, whichever is lower.
        g = self.transconductance_a_v
        self.zero_volts = min(max(self.offset_v, self.v_min), self.v_max)
        top = min(self.v_max, self.offset_v + self.i_max_a / g)
        top = max(top, self.zero_volts)
        # offset + i/g can round up by an ulp; step down until the window's top is proven.
        while top > self.zero_volts and self.output_current(top) > self.i_max_a:
            top = math.nextafter(top, -math.inf)
        self.top_volts = top

    def input_volts(self, current_a: float) -> float:
        """Input voltage [V] that makes the amplifier drive ``current_a`` [A].

        V_in = V_offset + I / g_m, clipped to the emit window (``zero_volts`` ..
        ``top_volts``): NaN, negative and zero commands give the 0 A voltage, anything at or
        above ``i_max_a`` (inf included) the voltage of ``i_max_a`` or the DAC's top.
        """
        if not current_a > 0.0:  # NaN too
            return self.zero_volts
        volts = self.offset_v + current_a / self.transconductance_a_v
        if volts > self.top_volts:  # inf too
            return self.top_volts
        if volts < self.zero_volts:
            return self.zero_volts
        return volts

    def output_current(self, volts: float) -> float:
        """Coil current [A] the stage drives for input ``volts`` [V] (the inverse)."""
        return (volts - self.offset_v) * self.transconductance_a_v

    def dac_volts(self, volts: float) -> float:
        """What the far end's DAC puts out when asked for ``volts``: it saturates at
        ``v_min`` / ``v_max`` (the fakes model their DAC with this)."""
        return min(max(volts, self.v_min), self.v_max)

    def coil_current(self, volts: float) -> float:
        """Coil current [A] when the far end's DAC is asked for ``volts`` [V]."""
        return self.output_current(self.dac_volts(volts))

    def current_range_a(self) -> tuple[float, float]:
        """Currents [A] at the two ends of the emit window (the lowest and the highest
        current any voltage this driver emits makes)."""
        return self.output_current(self.zero_volts), self.output_current(self.top_volts)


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
        Current <-> voltage conversion (and the status timeout).
    link
        The transport.
    i_max_a
        Clamp repeated here (capped at the 2.0 A hard limit).
    clock
        Monotonic time [s] for the status age (a test's own clock).
    """

    def __init__(
        self,
        amplifier: OPA549,
        link: AmplifierLink,
        i_max_a: float = I_MAX_HARD_LIMIT_A,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.amplifier = amplifier
        self.link = link
        self.i_max_a = min(i_max_a, I_MAX_HARD_LIMIT_A)
        self.status_timeout_s = amplifier.status_timeout_s
        self._clock = clock
        self.enabled = False
        #: The host's watchdog holds the safe state (told before each write): E/S low.
        self.host_safe = False
        self.thermal_fault = False
        self.link_fault = False
        # A dropped frame (as opposed to a lost link) clears with the next delivered one.
        self._fault_is_drop = False
        self.board_fault = False
        self.measured_a = math.nan
        #: When the last far-end status was decoded (None: none yet), and what it said.
        self.status_t: float | None = None
        #: When the newest sensor sample was taken in (None: the transport does not say).
        self.sample_t: float | None = None
        self.far_end_enabled = False
        #: Since when every setpoint has gone out with E/S high (None: the last had it low).
        self.es_high_since: float | None = None
        self._stale_reported = False
        self._disagreement_reported = False
        self.counts = {"amp_status_stale": 0, "amp_far_end_off": 0}
        self.last_written_a = 0.0
        self.writes = 0

    def _status_stale(self, now: float) -> bool:
        if self.status_t is None:
            return True
        # The status is judged against the newest sensor sample, which the far end sends
        # with it: a status stream that stopped while samples still arrive is stale; when
        # both stop, the samples are stale and the watchdog's stale check trips at its own
        # tolerance; a host held off the CPU is a stall, the loop's to catch.
        reference = self.sample_t if self.sample_t is not None else now
        return reference - self.status_t > self.status_timeout_s

    def _far_end_disagrees(self, now: float) -> bool:
        # The far end takes a tick or two to answer a rising E/S. Judged on statuses it
        # sent well after: one decoded more than the status timeout after E/S went high
        # that still says "off" is a far end that does not listen (heartbeat timeout, a
        # board that switched off), not one that is merely late.
        since, status_t = self.es_high_since, self.status_t
        return (
            since is not None
            and status_t is not None
            and not self.far_end_enabled
            and status_t - since > self.status_timeout_s
        )

    def _allowed(self, now: float) -> bool:
        return (
            self.enabled
            and not self.host_safe
            and not self.thermal_fault
            and not self.link_fault
            and not self.board_fault
            and not self._status_stale(now)
        )

    @property
    def output_allowed(self) -> bool:
        """E/S is high: enabled by the host, its watchdog armed, a fresh far-end status, and
        no thermal, board or link fault."""
        return self._allowed(self._clock())

    def _note_status(self, now: float) -> tuple[bool, bool]:
        """Stale status and far-end disagreement now; their rising edges are logged and
        counted while the port is enabled (before that, no status yet is not news)."""
        stale = self._status_stale(now)
        disagrees = self._far_end_disagrees(now)
        if not self.enabled:
            self._stale_reported = self._disagreement_reported = False
            return stale, disagrees
        if stale != self._stale_reported:
            self._stale_reported = stale
            if stale:
                self.counts["amp_status_stale"] += 1
                age = None if self.status_t is None else now - self.status_t
                _log.error(
                    "amplifier_status_stale",
                    reason="amplifier_status_stale",
                    age_s=age,
                    timeout_s=self.status_timeout_s,
                )
            else:
                _log.warning("amplifier_status_recovered")
        if disagrees != self._disagreement_reported:
            self._disagreement_reported = disagrees
            if disagrees:
                self.counts["amp_far_end_off"] += 1
                n = self.counts["amp_far_end_off"]
                # Each trip re-arms after its clean run and raises E/S again, so a far end
                # that stays off comes back every few tens of ms: log 1, 10, 100, ...
                if math.log10(n).is_integer():
                    _log.error(
                        "amplifier_far_end_off",
                        reason="amplifier_far_end_off",
                        count=n,
                        es_high_s=now - (self.es_high_since or now),
                    )
        return stale, disagrees

    def write(self, current_a: float) -> None:
        """Command ``current_a`` [A]; 0 A with E/S low unless :attr:`output_allowed`.

        Raises
        ------
        HalError
            From the link when it is gone (the port has marked itself faulted and disabled
            before the error leaves).
        """
        now = self._clock()
        self._note_status(now)
        allowed = self._allowed(now)
        if not allowed or not math.isfinite(current_a) or current_a <= 0.0:
            amps = 0.0
        else:
            amps = current_a if current_a < self.i_max_a else self.i_max_a
        if not allowed:
            self.es_high_since = None
        elif self.es_high_since is None:
            self.es_high_since = now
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
        self.es_high_since = None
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
        """Enable state, thermal and link faults, measured current as last read back.

        ``fault`` also covers a missing or stale far-end status and a far end that has
        not confirmed E/S high within ``status_timeout_s`` (see the module docstring).
        """
        now = self._clock()
        stale, disagrees = self._note_status(now)
        return AmplifierStatus(
            enabled=self._allowed(now),
            thermal_fault=self.thermal_fault,
            fault=self.link_fault or self.board_fault or stale or disagrees,
            measured_a=self.measured_a,
        )

    def report(
        self,
        thermal: bool,
        measured_a: float = math.nan,
        fault: bool = False,
        far_end_enabled: bool = True,
    ) -> None:
        """Feed back what the far end read from the amplifier (called by the transport).

        A rising thermal flag is logged as an error; the next write then sends 0 A with
        E/S low. ``fault`` is any other fault the board reports (overcurrent, supply) and
        gates the output the same way. ``far_end_enabled`` says whether the far end drives
        the amplifier now (E/S high there and no heartbeat timeout). Each report is a fresh
        status. Not per-tick logging: only the edges are logged.
        """
        self.status_t = self._clock()
        self.far_end_enabled = far_end_enabled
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

    def note_sample(self) -> None:
        """A sensor sample was taken in (the CAN link, whose status is a frame of its own,
        calls this for every sample it returns): the status age is measured from here."""
        self.sample_t = self._clock()

    def report_status_bits(self, status: int, measured_a: float = math.nan) -> None:
        """:meth:`report` from a :class:`hal.SampleStatus` word (the UDP sensor packet's
        and the serial board's status): thermal, board fault, and whether the far end is
        driving the amplifier (neither ``AMPLIFIER_DISABLED`` nor ``FAR_END_SAFE``). The
        status rides in the sample, so it is as fresh as the sample."""
        self.note_sample()
        self.report(
            thermal=bool(status & SampleStatus.AMPLIFIER_THERMAL),
            measured_a=measured_a,
            fault=bool(status & SampleStatus.AMPLIFIER_FAULT),
            far_end_enabled=not status & FAR_END_OFF_BITS,
        )

    def mark_link_fault(self, reason: str) -> None:
        """The link failed: hold 0 A and E/S low until :meth:`enable` is called again."""
        if not self.link_fault:
            _log.error("amplifier_link_fault", reason=reason)
        self.link_fault = True
