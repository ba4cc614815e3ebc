"""The simulated plant behind the HAL contract (docs/design.md 10, ``sim``).

One tick per command: :meth:`SimSensorPort.read` measures the plant as it is now, and
:meth:`SimCurrentPort.write` applies the current for one tick and advances the plant.
The seat model's first ``rest_ticks`` (the host's offset window) are the activation
window: the seat is at rest and the platform has not started, exactly as in the
application's simulator, so a virtual-clock ``seatctl run`` reproduces ``seatctl
simulate`` sample for sample.

The fakes of the hardware far ends (:mod:`drivers.fakes`) run this same seat.

Observation from outside the process: when ``SEATCTL_SIM_APPLIED_LOG`` names a file, the
simulated amplifier appends one line per change of its state (``enable``, ``safe``, and
``write <commanded A> applied <A reaching the coil> enabled <E/S>`` whenever one of them
changes), line-buffered so that a test can see the last state even after a ``kill -9``.
Like the hardware ports, the simulated amplifier holds E/S low while the host's watchdog
holds the safe state (:meth:`SimBackend.report_host_state`), and its log says so.
"""

from __future__ import annotations

import os
import time
from typing import IO, Any, Self

import numpy as np

from hal import (
    AmplifierStatus,
    Backend,
    BackendContext,
    CurrentPort,
    Sample,
    SampleStatus,
    SeatModel,
    SensorPort,
)

# The one dependency of drivers on the application: the plant kernels the simulated seat
# steps (the same code the simulator runs). Their parameters arrive in the SeatModel.
from seatctl.kernels.model.plant import IA, Q, command_history_size, plant_step, seat_acceleration
from seatctl.kernels.model.sensors import NoiseStream, measure

_NOISE_BLOCK = 4096

#: Environment variable naming the file the simulated amplifier logs its state to.
APPLIED_LOG_ENV = "SEATCTL_SIM_APPLIED_LOG"


class SimulatedSeat:
    """The seat, its actuator and its sensors, advanced one control tick at a time.

    Parameters
    ----------
    model
        The application's model of the seat: plant and sensor parameters, noise seed,
        base motion and activation ticks.
    period_s
        Control period [s].
    motion
        Base motion instead of ``model.motion`` (``motion.zdd`` per tick).
    rest_ticks
        Activation ticks at rest before the platform starts instead of
        ``model.rest_ticks``.
    repeat
        Play the excitation again from the start when it ends (a service runs forever);
        otherwise the platform holds still after it.
    """

    def __init__(
        self,
        model: SeatModel,
        period_s: float,
        motion: Any = None,
        rest_ticks: int | None = None,
        repeat: bool = True,
    ) -> None:
        self.period_s = period_s
        self.motion = motion if motion is not None else model.motion
        self._zdd = np.ascontiguousarray(self.motion.zdd)
        self._n_motion = len(self._zdd) - 1
        self._params = model.plant
        self._sensor_params = model.sensors
        self._noise = NoiseStream(model.noise_seed)
        self._noise_block = np.zeros((0, 3))
        self._noise_pos = 0
        self.rest_ticks = rest_ticks if rest_ticks is not None else model.rest_ticks
        self.repeat = repeat
        self.state = np.zeros(3)
        self.history = np.zeros(command_history_size(self._params))
        self._meas = np.zeros(3)
        self.tick = 0  # ticks since power-up, activation included
        self.last_current_a = 0.0
        self._warm_up()

    def _warm_up(self) -> None:
        # The activation window never steps the plant, so its kernels would otherwise load
        # (or, on a cold cache, compile) on the first tick of the run: do it on scratch
        # copies now.
        state, history = self.state.copy(), self.history.copy()
        seat_acceleration(state, history, 0, self._params)
        plant_step(state, history, 0, 0.0, 0.0, 0.0, self._params)

    @property
    def motion_tick(self) -> int:
        """Ticks since the platform started (negative during activation)."""
        return self.tick - self.rest_ticks

    def _zdd_at(self, k: int) -> float:
        if k < 0:
            return 0.0
        if k >= self._n_motion:
            if not self.repeat:
                return 0.0
            k %= self._n_motion
        return float(self._zdd[k])

    def _noise_row(self) -> np.ndarray:
        if self._noise_pos >= len(self._noise_block):
            self._noise_block = self._noise.draw(_NOISE_BLOCK)
            self._noise_pos = 0
        row = self._noise_block[self._noise_pos]
        self._noise_pos += 1
        return row

    def measure(self) -> tuple[float, float, float, float]:
        """Measured ``(acc_seat, acc_base, rel_disp, i_actual)`` at the current tick."""
        k = self.motion_tick
        if k < 0:
            acc_seat, acc_base, q = 0.0, 0.0, 0.0
        else:
            acc_seat = seat_acceleration(self.state, self.history, k, self._params)
            acc_base = self._zdd_at(k)
            q = float(self.state[Q])
        measure(acc_seat, acc_base, q, self._noise_row(), self._sensor_params, self._meas)
        return (
            float(self._meas[0]),
            float(self._meas[1]),
            float(self._meas[2]),
            float(self.state[IA]),
        )

    def apply(self, current_a: float) -> None:
        """Hold ``current_a`` for one tick and advance the seat."""
        self.last_current_a = current_a
        k = self.motion_tick
        if k >= 0:
            plant_step(
                self.state,
                self.history,
                k,
                current_a,
                self._zdd_at(k),
                self._zdd_at(k + 1),
                self._params,
            )
        self.tick += 1


class SimSensorPort(SensorPort):
    """Samples of the simulated seat, one per tick, never the same one twice."""

    def __init__(self, seat: SimulatedSeat) -> None:
        self._seat = seat
        self._last_seq = -1
        self.producing = True
        self.status_bits = 0

    def read(self, timeout_s: float) -> Sample | None:
        seq = self._seat.tick
        if not self.producing or seq == self._last_seq:
            return None
        self._last_seq = seq
        acc_seat, acc_base, rel_disp, i_actual = self._seat.measure()
        return Sample(
            seq=seq,
            t=seq * self._seat.period_s,
            acc_seat=acc_seat,
            acc_base=acc_base,
            rel_disp=rel_disp,
            i_meas=i_actual,
            status=self.status_bits,
        )


class SimCurrentPort(CurrentPort):
    """The simulated amplifier: what is written is what the coil driver gets."""

    def __init__(self, seat: SimulatedSeat) -> None:
        self._seat = seat
        self.enabled = False
        #: The host's watchdog holds the safe state: E/S low until it re-arms.
        self.host_safe = False
        self.thermal_fault = False
        self.last_written_a = 0.0
        self.writes = 0
        path = os.environ.get(APPLIED_LOG_ENV)
        self._log: IO[str] | None = open(path, "a", buffering=1) if path else None  # noqa: SIM115
        self._logged: tuple[float, float, bool] | None = None

    @property
    def output_allowed(self) -> bool:
        """E/S is high: enabled, the host's watchdog armed, no thermal shutdown."""
        return self.enabled and not self.host_safe and not self.thermal_fault

    def _observe(self, event: str, enabled: bool) -> None:
        if self._log is not None:
            self._log.write(f"{time.monotonic():.6f} {event} enabled {int(enabled)}\n")

    def write(self, current_a: float) -> None:
        allowed = self.output_allowed
        applied = current_a if allowed else 0.0
        self.last_written_a = current_a
        self.writes += 1
        self._seat.apply(applied)
        if self._log is not None and self._logged != (current_a, applied, allowed):
            self._logged = (current_a, applied, allowed)
            self._observe(f"write {current_a!r} applied {applied!r}", allowed)

    def enable(self) -> None:
        self.enabled = True
        self._observe("enable", self.enabled)

    def safe(self) -> None:
        self.last_written_a = 0.0
        self.enabled = False
        self._seat.last_current_a = 0.0
        self._logged = None
        self._observe("safe", self.enabled)

    def close_log(self) -> None:
        """Close the observation log, if any (later state changes go unlogged)."""
        if self._log is not None:
            self._log.close()
            self._log = None

    def status(self) -> AmplifierStatus:
        return AmplifierStatus(
            enabled=self.output_allowed,
            thermal_fault=self.thermal_fault,
            fault=False,
            measured_a=self._seat.last_current_a,
        )


class SimBackend(Backend):
    """The ``sim`` backend: the simulated seat behind the HAL ports."""

    name = "sim"
    simulates_seat = True

    def __init__(self, seat: SimulatedSeat) -> None:
        self.seat = seat
        self._sensors = SimSensorPort(seat)
        self._current = SimCurrentPort(seat)
        self.is_open = False

    @classmethod
    def from_context(cls, context: BackendContext, **options: Any) -> Self:
        """Build from the context's seat model and period; ``motion`` (a base motion
        instead of the model's) and ``repeat`` optional."""
        return cls(
            SimulatedSeat(
                context.seat_model(),
                context.limits.period_s,
                motion=options.get("motion"),
                repeat=bool(options.get("repeat", True)),
            )
        )

    @property
    def sensors(self) -> SimSensorPort:
        return self._sensors

    @property
    def current(self) -> SimCurrentPort:
        return self._current

    def open(self) -> None:
        self.is_open = True

    def close(self) -> None:
        self._current.safe()
        self._current.close_log()
        self.is_open = False

    def report_host_state(self, safe: bool, trips: int) -> None:
        """While the host's watchdog holds the safe state the amplifier's E/S is low."""
        self._current.host_safe = safe

    # Fault injection for tests and for commissioning drills.
    def stop_sensors(self) -> None:
        """Sensors stop producing samples (a cable pulled, a target stalled)."""
        self._sensors.producing = False

    def resume_sensors(self) -> None:
        """Sensors produce again."""
        self._sensors.producing = True

    def set_thermal_fault(self, active: bool) -> None:
        """The amplifier reports (or clears) a thermal shutdown."""
        self._current.thermal_fault = active
        self._sensors.status_bits = int(SampleStatus.AMPLIFIER_THERMAL) if active else 0
