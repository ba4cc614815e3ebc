"""Figures shared by ``simulate``, ``compare`` and ``report`` (matplotlib, Agg, PNG)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import NDArray

from seatctl.metrics.comfort import spectrum

Series = Mapping[str, NDArray[np.float64]]


def time_histories(
    path: Path,
    t: NDArray[np.float64],
    runs: Mapping[str, Series],
    title: str,
    window_s: tuple[float, float] | None = None,
) -> Path:
    """Seat acceleration, relative displacement and command current per run, stacked
    (the paper's Figs. 12, 14, 15). ``runs`` maps a label to its channels
    ``acc_seat``, ``rel_disp`` [m], ``i_cmd`` and optionally ``acc_base``."""
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    mask = np.ones_like(t, dtype=bool)
    if window_s is not None:
        mask = (t >= window_s[0]) & (t <= window_s[1])
    first = next(iter(runs.values()))
    if "acc_base" in first:
        axes[0].plot(t[mask], first["acc_base"][mask], color="0.7", lw=0.8, label="base")
    for label, ch in runs.items():
        axes[0].plot(t[mask], ch["acc_seat"][mask], lw=0.9, label=label)
        axes[1].plot(t[mask], 1e3 * ch["rel_disp"][mask], lw=0.9, label=label)
        axes[2].plot(t[mask], ch["i_cmd"][mask], lw=0.9, label=label)
    axes[0].set_ylabel("seat acc. [m/s²]")
    axes[1].set_ylabel("rel. disp. [mm]")
    axes[2].set_ylabel("command [A]")
    axes[2].set_xlabel("time [s]")
    axes[0].legend(loc="upper right", fontsize=8, ncol=3)
    axes[0].set_title(title)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def acceleration_spectra(
    path: Path,
    fs_hz: float,
    runs: Mapping[str, NDArray[np.float64]],
    title: str,
    f_max_hz: float = 20.0,
) -> Path:
    """Amplitude spectra of seat acceleration per run (the paper's Fig. 15e)."""
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for label, acc in runs.items():
        f, amp = spectrum(acc, fs_hz)
        keep = f <= f_max_hz
        ax.plot(f[keep], amp[keep], lw=0.9, label=label)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("amplitude [m/s²]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def metric_bars(
    path: Path, labels: Sequence[str], metrics: Mapping[str, Sequence[float]], title: str
) -> Path:
    """Grouped bar chart of metrics per controller (the paper's Fig. 16)."""
    names = list(metrics)
    fig, axes = plt.subplots(1, len(names), figsize=(4 * len(names), 4))
    axes_list = np.atleast_1d(axes)
    for ax, name in zip(axes_list, names, strict=True):
        ax.bar(range(len(labels)), metrics[name], color=[f"C{i}" for i in range(len(labels))])
        ax.set_xticks(range(len(labels)), labels, rotation=30, ha="right", fontsize=8)
        ax.set_title(name)
        ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
