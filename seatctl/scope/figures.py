"""The scope's figures, computed from telemetry rows with the project's metrics code.

:class:`LiveFigures` takes rows as they arrive (live) or all at once (a recording) and
keeps what the page shows: the comfort figures with the run summary's keys, the
watchdog's state and trip log, loop health and the transmissibility estimate.

The since-start figures are those of the daemon's summary
(:func:`seatctl.metrics.summary.compute_metrics`): the Wk filter runs causally from rest
over the fresh samples (the daemon's summary keeps only those), and the sums start after
the same start-up skip, so at the end of a run they agree with it to rounding. The
streaming filter keeps ``scipy.signal.sosfilt``'s state between calls, which gives the
same output as filtering the whole record at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy import signal

from seatctl.metrics.transmissibility import transmissibility
from seatctl.metrics.weighting import wk_sos

#: The page's strip charts span this long [s].
WINDOW_S = 10.0
#: The transmissibility estimate's span [s] and Welch segment [s].
SPECTRUM_WINDOW_S = 30.0
SPECTRUM_SEGMENT_S = 10.0
#: Histogram bins of wake-up latency and compute time [s].
HIST_EDGES_S = np.concatenate([[0.0], np.geomspace(1e-6, 0.1, 41)])


@dataclass(frozen=True, slots=True)
class Trip:
    """One watchdog trip: when (run time [s]) and why."""

    t_s: float
    reason: str


class _Rolling:
    """The last ``n`` values of a few channels, in a preallocated circular array."""

    def __init__(self, n: int, width: int) -> None:
        self.data = np.full((n, width), np.nan)
        self.n = n
        self.count = 0

    def extend(self, values: npt.NDArray[np.float64]) -> None:
        k = len(values)
        if k >= self.n:
            self.data[:] = values[-self.n :]
            self.count += k
            self.data = np.roll(self.data, self.count % self.n, axis=0)
            return
        idx = (np.arange(self.count, self.count + k)) % self.n
        self.data[idx] = values
        self.count += k

    def ordered(self) -> npt.NDArray[np.float64]:
        if self.count < self.n:
            return self.data[: self.count]
        start = self.count % self.n
        return np.concatenate([self.data[start:], self.data[:start]])


class LiveFigures:
    """Figures of one run, updated row block by row block.

    Parameters
    ----------
    header
        The telemetry header (``period_s``, ``skip_s``, ``reason_names``, ...).
    """

    def __init__(self, header: dict[str, Any]) -> None:
        self.header = header
        self.period_s = float(header["period_s"])
        self.fs_hz = 1.0 / self.period_s
        self.skip_n = max(0, math.ceil(float(header.get("skip_s", 2.0)) * self.fs_hz - 1e-9))
        self.reasons: list[str] = list(header["reason_names"])
        sos = wk_sos(self.fs_hz)
        self._sos = sos
        self._zi_seat = np.zeros((sos.shape[0], 2))
        self._zi_base = np.zeros((sos.shape[0], 2))
        self.fresh_n = 0
        self._sum_seat2 = self._sum_seat4 = self._sum_base2 = self._sum_i = 0.0
        self._n_eval = 0
        n10 = int(round(WINDOW_S * self.fs_hz))
        # weighted seat, weighted base, fresh flag
        self._window = _Rolling(n10, 2)
        self._spectrum = _Rolling(int(round(SPECTRUM_WINDOW_S * self.fs_hz)), 2)
        self._timing = _Rolling(n10, 3)  # wake, compute, missed
        self.trips: list[Trip] = []
        self._last_counts: npt.NDArray[np.float64] | None = None
        self.latched = False
        self.active_reason = "none"
        self.last_t_s = math.nan
        self.last_i_cmd = math.nan
        self.theta_hat = math.nan
        self.overruns = 0
        self.ticks = 0
        self.missed_slots = 0
        self.stale_ticks = 0

    def update(self, rows: npt.NDArray[np.void]) -> None:
        """Take new telemetry (or recording) rows, oldest first."""
        if len(rows) == 0:
            return
        self.ticks += len(rows)
        fresh = rows["fresh"] > 0.5
        seat = rows["acc_seat"][fresh]
        base = rows["acc_base"][fresh]
        cur = rows["i_cmd"][fresh]
        if len(seat):
            seat_w, self._zi_seat = signal.sosfilt(self._sos, seat, zi=self._zi_seat)
            base_w, self._zi_base = signal.sosfilt(self._sos, base, zi=self._zi_base)
            first = self.fresh_n
            self.fresh_n += len(seat)
            keep = np.arange(first, self.fresh_n) >= self.skip_n
            if keep.any():
                self._sum_seat2 += float(np.sum(seat_w[keep] ** 2))
                self._sum_seat4 += float(np.sum(seat_w[keep] ** 4))
                self._sum_base2 += float(np.sum(base_w[keep] ** 2))
                self._sum_i += float(np.sum(cur[keep]))
                self._n_eval += int(np.count_nonzero(keep))
            self._window.extend(np.column_stack([seat_w, base_w]))
            self._spectrum.extend(np.column_stack([base, seat]))
        self.stale_ticks += int(np.count_nonzero(~fresh))
        missed = rows["missed"]
        self.overruns += int(np.count_nonzero(missed > 0))
        self.missed_slots += int(np.sum(missed))
        self._timing.extend(np.column_stack([rows["wake_latency_s"], rows["compute_s"], missed]))
        self._watchdog(rows)
        last = rows[-1]
        self.last_t_s = float(last["t"])
        self.last_i_cmd = float(last["i_cmd"])
        self.theta_hat = float(last["theta_hat"])

    def _watchdog(self, rows: npt.NDArray[np.void]) -> None:
        names = [f"wd_trips_{r}" for r in self.reasons]
        counts = np.column_stack([rows[n] for n in names])
        previous = counts[0] if self._last_counts is None else self._last_counts
        steps = np.diff(np.vstack([previous, counts]), axis=0)
        for i, j in zip(*np.nonzero(steps > 0), strict=True):
            self.trips.append(Trip(float(rows["t"][i]), self.reasons[j]))
        self._last_counts = counts[-1].copy()
        last = rows[-1]
        self.latched = bool(last["wd_latched"] > 0.5)
        active = int(last["wd_active_reason"])
        if active:
            self.active_reason = self.reasons[active]
        elif self.latched and self.trips:
            self.active_reason = self.trips[-1].reason
        else:
            self.active_reason = "none"

    def watchdog_text(self) -> str:
        """``armed`` or ``latched <reason>`` (the page's ``data-watchdog`` text)."""
        return f"latched {self.active_reason}" if self.latched else "armed"

    def metrics(self) -> dict[str, float | None]:
        """The figures with the run summary's keys (SI units; None when not yet known)."""
        n = self._n_eval

        def known(x: float) -> float | None:
            return x if math.isfinite(x) else None

        fw = math.sqrt(self._sum_seat2 / n) if n else math.nan
        base_fw = math.sqrt(self._sum_base2 / n) if n else math.nan
        window = self._window.ordered()
        fw10 = float(np.sqrt(np.mean(window[:, 0] ** 2))) if len(window) else math.nan
        base10 = float(np.sqrt(np.mean(window[:, 1] ** 2))) if len(window) else math.nan
        theta = self.theta_hat
        return {
            "fw_rms": known(fw),
            "fw_rms_10s": known(fw10),
            "fw_rms_base": known(base_fw),
            "fw_rms_base_10s": known(base10),
            "seat": known(fw / base_fw) if n and base_fw > 0 else None,
            "vdv": known((self._sum_seat4 * self.period_s) ** 0.25) if n else None,
            "i_mean": known(self._sum_i / n) if n else None,
            "mass_kg": known(1.0 / theta) if theta > 0 else None,
            "i_cmd": known(self.last_i_cmd),
            "t": known(self.last_t_s),
        }

    def health(self) -> dict[str, Any]:
        """Loop health over the last 10 s: histograms, overruns, stalls."""
        timing = self._timing.ordered()
        wake, _ = np.histogram(timing[:, 0], HIST_EDGES_S) if len(timing) else ([], None)
        comp, _ = np.histogram(timing[:, 1], HIST_EDGES_S) if len(timing) else ([], None)
        p99 = float(np.percentile(timing[:, 0], 99)) if len(timing) else math.nan
        return {
            "edges_s": HIST_EDGES_S.tolist(),
            "wake": np.asarray(wake).tolist(),
            "compute": np.asarray(comp).tolist(),
            "wake_p99_s": p99 if math.isfinite(p99) else None,
            "overruns": self.overruns,
            "stalls": sum(1 for trip in self.trips if trip.reason == "stall"),
            "missed_slots": self.missed_slots,
            "stale_ticks": self.stale_ticks,
            "ticks": self.ticks,
        }

    def spectrum(self) -> dict[str, Any] | None:
        """Seat-over-base transmissibility of the last 30 s (H1, 10 s Welch segments)."""
        data = self._spectrum.ordered()
        if len(data) < int(SPECTRUM_SEGMENT_S * self.fs_hz):
            return None
        tr = transmissibility(data[:, 0], data[:, 1], self.fs_hz, segment_s=SPECTRUM_SEGMENT_S)
        f = np.asarray(tr.freq_hz)
        band = (f > 0.3) & (f <= 20.0)
        mag = tr.gain[band]
        return {
            "f_hz": f[band].round(4).tolist(),
            "mag": [None if not math.isfinite(x) else round(float(x), 5) for x in mag],
        }
