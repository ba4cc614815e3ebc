"""Measured against fitted loops, the paper's Fig. 5: force-displacement and force-velocity.

One PNG per test, with the two panels side by side, so a user can flip through a
characterisation campaign and see where the model departs from the damper. Uses the
non-interactive Agg backend: the tool runs on rig PCs and CI machines without a display.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # after use("Agg"): no display needed
import numpy as np
from numpy.typing import NDArray

from seatctl.errors import UsageError
from seatctl.identify.datasets import ForceTest


def plot_loops(
    tests: Sequence[ForceTest],
    predict: Callable[[ForceTest], NDArray[np.float64]],
    out_dir: str | Path,
    *,
    title: str = "",
    scores: dict[str, float] | None = None,
) -> list[Path]:
    """Write ``<test>.png`` per test with measured and fitted loops (paper Fig. 5).

    Parameters
    ----------
    tests
        The tests to draw.
    predict
        Fitted force [N] along a test (``DamperFit.predict``, ``SpringFit.predict``).
    out_dir
        Directory for the PNGs (created if missing).
    title
        Prefix of each figure's title (``"damper"``).
    scores
        Test name -> NRMSE, printed in the title when given.

    Returns
    -------
    list of pathlib.Path
        The files written, in the order of ``tests``.
    """
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"--plot {out}: cannot create the directory ({exc.strerror})") from exc
    written: list[Path] = []
    for test in tests:
        fitted = predict(test)
        fig, (ax_x, ax_v) = plt.subplots(1, 2, figsize=(10.0, 4.0), constrained_layout=True)
        for ax, motion, label in (
            (ax_x, test.x_m * 1e3, "displacement [mm]"),
            (ax_v, test.v_m_s * 1e3, "velocity [mm/s]"),
        ):
            ax.plot(motion, test.force_n, color="0.55", lw=1.2, label="measured")
            ax.plot(motion, fitted, color="tab:red", lw=1.0, ls="--", label="fitted")
            ax.set_xlabel(label)
            ax.set_ylabel("force [N]")
            ax.grid(True, lw=0.3)
        ax_x.legend(loc="upper left")
        head = f"{title}: " if title else ""
        score = ""
        if scores and test.name in scores:
            score = f"  (NRMSE {100.0 * scores[test.name]:.2f} %)"
        fig.suptitle(f"{head}{test.name}{score}")
        path = out / f"{Path(test.name).stem}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written
