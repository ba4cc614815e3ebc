"""Markdown report and figures of a :class:`~seatctl.studies.comparison.ComparisonResult`."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

from seatctl import __version__
from seatctl.config.controllers import COMPARED, MASS_SWEEP
from seatctl.studies.comparison import (
    CASES,
    EM_CLASSES,
    MASSES_KG,
    ComparisonResult,
    reduction_pct,
)

#: Case labels of the headroom table (the paper's random case is EM3).
_CASE_LABEL = {"random": "em3"}

#: The paper's published simulation numbers (Feng et al. 2025, section 3.3).
PAPER_TABLE3_BUMP = {  # peak-to-peak acceleration [m/s^2], relative displacement [mm]
    "passive": (2.85, 18.38),
    "skyhook": (2.14, 7.12),
    "abc": (1.95, 9.01),
    "abcc": (1.78, 8.02),
}
PAPER_HARMONIC_REDUCTION = {
    "acc_vs_passive": 67.21,
    "rd_vs_passive": 63.11,
    "acc_vs_abc": 20.67,
    "rd_vs_abc": 31.93,
}
PAPER_FIG16_REDUCTION = {  # ABC-C against passive and against ABC, percent
    "passive": {"fw_rms": 48.6, "vdv": 62.3, "rms_rd": 56.69},
    "abc": {"fw_rms": 31.52, "vdv": 35.14, "rms_rd": 20.5},
}
PAPER_TABLE4 = {  # 50, 70, 90, 110 kg
    ("harmonic", "passive"): (1.48, 1.25, 1.01, 0.96),
    ("harmonic", "abcc"): (0.98, 0.98, 0.97, 0.96),
    ("bump", "passive"): (3.05, 2.86, 2.54, 2.48),
    ("bump", "abcc"): (1.77, 1.78, 1.81, 1.79),
    ("random", "passive"): (1.5663, 1.5006, 1.4862, 1.4739),
    ("random", "abcc"): (0.7863, 0.7854, 0.7869, 0.7760),
}
#: Which metric Table 4 reports per case.
TABLE4_METRIC = {"harmonic": "acc_peak", "bump": "acc_pp", "random": "fw_rms"}


def _f(value: float, digits: int = 3) -> str:
    if value is None or not math.isfinite(value):
        return "–"
    return f"{value:.{digits}f}"


def _pct(value: float) -> str:
    if not math.isfinite(value):
        return "–"
    return f"{value:+.1f} %"


def _yes(flag: bool) -> str:
    return "**yes**" if flag else "**no**"


def claims(result: ComparisonResult) -> list[tuple[str, str, str, bool]]:
    """The paper's claims checked on this simulation: (claim, paper, here, holds)."""
    rows: list[tuple[str, str, str, bool]] = []
    fw = {c: result.find("random", c).metrics["fw_rms"] for c in COMPARED}
    rd = {c: result.find("random", c).metrics["rms_rd"] for c in COMPARED}
    # The paper's Table 3 ranks the laws by their bump peak-to-peak, best first.
    paper_order = sorted(PAPER_TABLE3_BUMP, key=lambda c: PAPER_TABLE3_BUMP[c][0])
    order = all(fw[a] < fw[b] for a, b in itertools.pairwise(paper_order))
    rows.append(
        (
            "EM3 FW-RMS ordering ABC-C < ABC < skyhook < passive",
            "yes (Fig. 16)",
            " < ".join(f"{c} {fw[c]:.3f}" for c in paper_order),
            order,
        )
    )
    red = reduction_pct(fw["abcc"], fw["passive"])
    rows.append(
        ("EM3 FW-RMS reduction of ABC-C against passive", "48.6 %", f"{red:.1f} %", red >= 40.0)
    )
    red_abc = reduction_pct(fw["abcc"], fw["abc"])
    rows.append(
        (
            "EM3 FW-RMS reduction of ABC-C against ABC (the compensator's gain)",
            "31.5 %",
            f"{red_abc:.1f} %",
            red_abc >= 25.0,
        )
    )
    rows.append(
        (
            "EM3 RMS_rd of ABC-C below passive",
            "yes (-56.7 %)",
            f"{rd['abcc'] * 1e3:.2f} mm vs {rd['passive'] * 1e3:.2f} mm",
            rd["abcc"] < rd["passive"],
        )
    )
    rows.append(
        (
            "EM3 RMS_rd of ABC-C below ABC",
            "yes (-20.5 %)",
            f"{rd['abcc'] * 1e3:.2f} mm vs {rd['abc'] * 1e3:.2f} mm",
            rd["abcc"] < rd["abc"],
        )
    )
    paper_fw = fw["abcc-paper"]
    rows.append(
        (
            "The paper's compensator (abcc-paper) beats ABC on EM3",
            "yes",
            f"{paper_fw:.3f} vs {fw['abc']:.3f}",
            paper_fw < fw["abc"],
        )
    )
    best = result.best_constant("random")
    rows.append(
        (
            "ABC-C no worse than the best constant current on EM3 (not in the paper)",
            "not shown",
            f"{fw['abcc']:.3f} vs {best.metrics['fw_rms']:.3f} at {best.current_a:g} A",
            fw["abcc"] <= best.metrics["fw_rms"],
        )
    )
    bump = {c: result.find("bump", c).metrics["acc_pp"] for c in COMPARED}
    rows.append(
        (
            "Bump: ABC-C lowest peak-to-peak acceleration",
            "yes (Table 3)",
            f"{bump['abcc']:.3f} m/s² (passive {bump['passive']:.3f})",
            bump["abcc"] == min(bump[c] for c in PAPER_TABLE3_BUMP),
        )
    )
    harm_red = reduction_pct(
        result.find("harmonic", "abcc").metrics["acc_peak"],
        result.find("harmonic", "passive").metrics["acc_peak"],
    )
    rows.append(
        (
            "Harmonic 2 Hz: ABC-C acceleration amplitude against passive",
            "-67.2 %",
            f"{-harm_red:+.1f} %",
            harm_red >= 50.0,
        )
    )
    spread = _mass_spread(result, "random", "abcc")
    rows.append(
        (
            "ABC-C FW-RMS on EM3 nearly independent of mass (50-110 kg)",
            "yes (Table 4, 1.4 %)",
            f"spread {spread:.1f} %",
            spread <= 10.0,
        )
    )
    return rows


def _mass_series(result: ComparisonResult, case: str, controller: str, metric: str) -> list[float]:
    return [result.find(case, controller, mass_kg=m).metrics[metric] for m in MASSES_KG]


def _mass_spread(result: ComparisonResult, case: str, controller: str) -> float:
    values = _mass_series(result, case, controller, TABLE4_METRIC[case])
    return 100.0 * (max(values) / min(values) - 1.0)


def write_report(result: ComparisonResult, out_dir: Path, *, plots: bool = True) -> Path:
    """Write ``report.md`` (and PNG figures) into ``out_dir``; returns the report path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    cfg = result.config
    lines: list[str] = []
    add = lines.append
    add("# seatctl compare: the paper's controllers on the simulated seat")
    add("")
    add(
        f"seatctl {__version__}. Plant: {cfg.plant.mass_kg:g} kg, transport delay "
        f"{cfg.plant.delay_s * 1e3:g} ms, coil lag {cfg.plant.current_lag_s * 1e3:g} ms, "
        f"sensor noise on, state estimator in the loop. Gains: k1 = {cfg.controller.k1:g}, "
        f"k2 = {cfg.controller.k2:g}, eps10 = {cfg.controller.eps10_hz:g} Hz, "
        f"eps20 = {cfg.controller.eps20_hz:g} Hz, tau_c = {cfg.controller.tau_c_s * 1e3:g} ms, "
        f"bias {cfg.controller.i_min_a:g} A. Metrics on the measured channels "
        "(ISO 2631-1 Wk), window after the start-up transient (bump: whole record)."
    )
    add("")
    add(
        "`abcc` is seatctl's ABC-C (predictive delay compensation with a high-frequency "
        "back-off and a limit on how fast its current may fall, "
        + (
            f"{cfg.controller.release_rate_a_s:g} A/s"
            if cfg.controller.release_rate_a_s > 0
            else "here switched off"
        )
        + "; see docs/design.md §5.1); `abcc-paper` is the "
        "compensator exactly as the paper writes it. `passive` is 0 A."
    )
    add("")
    add("## Which of the paper's claims this simulation reproduces")
    add("")
    add("| claim | paper | here | holds |")
    add("|---|---|---|---|")
    for claim, paper, here, holds in claims(result):
        add(f"| {claim} | {paper} | {here} | {_yes(holds)} |")
    add("")

    add("## Table 3 shape: bump, peak-to-peak (paper's numbers beside)")
    add("")
    add(
        "| controller | acc. p-p [m/s²] | paper | reduction | paper | rel. disp. p-p [mm] | "
        "paper | reduction |"
    )
    add("|---|---|---|---|---|---|---|---|")
    ref = result.find("bump", "passive").metrics
    for c in COMPARED:
        m = result.find("bump", c).metrics
        bump_paper = PAPER_TABLE3_BUMP.get(c)
        p_acc = _f(bump_paper[0], 2) if bump_paper else "–"
        p_rd = _f(bump_paper[1], 2) if bump_paper else "–"
        p_red = (
            f"{100 * (1 - bump_paper[0] / PAPER_TABLE3_BUMP['passive'][0]):.1f} %"
            if bump_paper and c != "passive"
            else "–"
        )
        add(
            f"| {c} | {_f(m['acc_pp'])} | {p_acc} | "
            f"{_pct(reduction_pct(m['acc_pp'], ref['acc_pp']))} | {p_red} | "
            f"{_f(m['rd_pp'] * 1e3, 2)} | {p_rd} | "
            f"{_pct(reduction_pct(m['rd_pp'], ref['rd_pp']))} |"
        )
    add("")

    add("## Harmonic, 2 Hz, 8 mm")
    add("")
    add(
        "| controller | acc. amplitude [m/s²] | reduction vs passive | rel. disp. amplitude "
        "[mm] | reduction vs passive |"
    )
    add("|---|---|---|---|---|")
    ref = result.find("harmonic", "passive").metrics
    for c in COMPARED:
        m = result.find("harmonic", c).metrics
        add(
            f"| {c} | {_f(m['acc_peak'])} | {_pct(reduction_pct(m['acc_peak'], ref['acc_peak']))}"
            f" | {_f(m['rd_pp'] * 500, 2)} | {_pct(reduction_pct(m['rd_pp'], ref['rd_pp']))} |"
        )
    add("")
    add(
        f"Paper: ABC-C {PAPER_HARMONIC_REDUCTION['acc_vs_passive']} % lower acceleration and "
        f"{PAPER_HARMONIC_REDUCTION['rd_vs_passive']} % lower relative displacement than passive."
    )
    add("")

    add("## Figure 16 shape: ISO 7096 EM3 random input")
    add("")
    add(
        "| controller | FW-RMS [m/s²] | VDV [m/s^1.75] | RMS_rd [mm] | SEAT | mean current [A] | "
        "FW-RMS red. | VDV red. | RMS_rd red. |"
    )
    add("|---|---|---|---|---|---|---|---|---|")
    ref = result.find("random", "passive").metrics
    for c in COMPARED:
        m = result.find("random", c).metrics
        add(
            f"| {c} | {_f(m['fw_rms'])} | {_f(m['vdv'])} | {_f(m['rms_rd'] * 1e3, 2)} | "
            f"{_f(m['seat'])} | {_f(m['i_mean'], 2)} | "
            f"{_pct(reduction_pct(m['fw_rms'], ref['fw_rms']))} | "
            f"{_pct(reduction_pct(m['vdv'], ref['vdv']))} | "
            f"{_pct(reduction_pct(m['rms_rd'], ref['rms_rd']))} |"
        )
    add("")
    pp = PAPER_FIG16_REDUCTION["passive"]
    add(
        f"Paper: ABC-C against passive {pp['fw_rms']} % (FW-RMS), {pp['vdv']} % (VDV), "
        f"{pp['rms_rd']} % (RMS_rd) lower; on the rig 26.9 %, 29.3 %, 58.5 %."
    )
    add("")

    add("## Table 4 shape: mass sweep")
    add("")
    add(
        "| case | controller | " + " | ".join(f"{m:g} kg" for m in MASSES_KG) + " | spread | "
        "paper |"
    )
    add("|---|---|" + "---|" * len(MASSES_KG) + "---|---|")
    for case in CASES:
        for c in MASS_SWEEP:
            values = _mass_series(result, case, c, TABLE4_METRIC[case])
            mass_paper = PAPER_TABLE4.get((case, c))
            paper_text = " / ".join(f"{v:g}" for v in mass_paper) if mass_paper else "–"
            spread = 100.0 * (max(values) / min(values) - 1.0)
            add(
                f"| {case} ({TABLE4_METRIC[case]}) | {c} | "
                + " | ".join(_f(v) for v in values)
                + f" | {spread:.1f} % | {paper_text} |"
            )
    add("")

    add("## The honest baseline: constant currents")
    add("")
    add("The passive seat at constant currents; a semi-active law must beat the best of them.")
    add("")
    cases_with_baseline = [c for c in (*CASES, *EM_CLASSES) if result.constant_current_runs(c)]
    add(
        "| case | 0 A FW-RMS | best constant | its FW-RMS | its VDV | abcc FW-RMS | vs best |"
        " abcc VDV | vs best VDV | abc FW-RMS | skyhook FW-RMS |"
    )
    add("|---|---|---|---|---|---|---|---|---|---|---|")
    beaten = 0
    for case in cases_with_baseline:
        best = result.best_constant(case, "fw_rms")
        best_vdv = result.best_constant(case, "vdv")
        zero = result.constant_current_runs(case)[0].metrics
        a = result.find(case, "abcc").metrics
        beaten += a["fw_rms"] <= best.metrics["fw_rms"]
        add(
            f"| {case} | {_f(zero['fw_rms'])} | {best.current_a:g} A | "
            f"{_f(best.metrics['fw_rms'])} | {_f(best_vdv.metrics['vdv'])} | {_f(a['fw_rms'])} | "
            f"{_pct(-reduction_pct(a['fw_rms'], best.metrics['fw_rms']))} | {_f(a['vdv'])} | "
            f"{_pct(-reduction_pct(a['vdv'], best_vdv.metrics['vdv']))} | "
            f"{_f(result.find(case, 'abc').metrics['fw_rms'])} | "
            f"{_f(result.find(case, 'skyhook').metrics['fw_rms'])} |"
        )
    add("")
    add(
        f"abcc is at or below the best constant current's FW-RMS on {beaten} of "
        f"{len(cases_with_baseline)} cases."
    )
    add("")

    lines += headroom_lines(result)

    if plots:
        add("## Figures")
        add("")
        for path in write_plots(result, out_dir):
            add(f"![{path.stem}]({path.name})")
            add("")
    report = out_dir / "report.md"
    report.write_text("\n".join(lines), encoding="utf-8")
    return report


def headroom_lines(result: ComparisonResult) -> list[str]:
    """The report's section on the clairvoyant bound and each law's share of the headroom.

    Parameters
    ----------
    result
        A comparison with bounds (:func:`seatctl.studies.comparison.compute_bounds`).

    Returns
    -------
    list of str
        Markdown lines; empty when no bound was computed.
    """
    if not result.bounds:
        return []
    lines = [
        "## Against what is possible: the clairvoyant bound",
        "",
        "The bound is the best current plan any law could play (`seatctl bound`: it knows "
        "the true state and the whole future base motion, and plays its plan through the "
        "same delay and coil lag). The headroom is best constant − bound; a law's share is "
        "(best constant − law) / (best constant − bound): 100 % is the bound, 0 % the best "
        "constant current, negative worse than it. FW-RMS [m/s²], 60 s runs.",
        "",
        "| case | mass | best constant | its FW-RMS | bound | headroom | "
        + " | ".join(COMPARED)
        + " |",
        "|---|---|---|---|---|---|" + "---|" * len(COMPARED),
    ]
    below = 0
    for b in result.bounds:
        best = result.best_constant(b.case, "fw_rms", b.mass_kg)
        best_fw = best.metrics["fw_rms"]
        cells = []
        laws = [result.find(b.case, c, b.mass_kg).metrics["fw_rms"] for c in COMPARED]
        below += b.metrics["fw_rms"] <= min(laws)
        for c, law in zip(COMPARED, laws, strict=True):
            share = result.headroom_share(b.case, c, b.mass_kg)
            share_text = (
                "–" if share is None or not math.isfinite(share) else f"{100 * share:+.0f} %"
            )
            cells.append(f"{_f(law)} ({share_text})")
        lines.append(
            f"| {_CASE_LABEL.get(b.case, b.case)} | {b.mass_kg:g} kg | {best.current_a:g} A | "
            f"{_f(best_fw)} | {_f(b.metrics['fw_rms'])} | "
            f"{_pct(reduction_pct(b.metrics['fw_rms'], best_fw))} | " + " | ".join(cells) + " |"
        )
    lines += [
        "",
        f"The bound is at or below every law on {below} of {len(result.bounds)} cases.",
        "",
    ]
    return lines


def write_plots(result: ComparisonResult, out_dir: Path) -> list[Path]:
    """Time histories and spectra per case (paper Figs. 12, 14, 15) and the metric bars."""
    from seatctl.studies import plots

    paths: list[Path] = []
    windows = {"harmonic": (2.0, 4.0), "bump": (1.0, 4.0), "random": (20.0, 30.0)}
    for case in CASES:
        runs = {}
        acc = {}
        t = None
        fs = 1000.0
        for c in COMPARED:
            tr = result.find(case, c).trace
            if tr is None:
                continue
            t = tr.t
            fs = 1.0 / tr.period_s
            runs[c] = {
                "acc_seat": tr.channel("acc_seat"),
                "rel_disp": tr.channel("rel_disp"),
                "i_cmd": tr.channel("i_cmd"),
                "acc_base": tr.channel("acc_base"),
            }
            acc[c] = tr.channel("acc_seat")
        if t is None:
            continue
        paths.append(
            plots.time_histories(
                out_dir / f"{case}-time.png",
                t,
                runs,
                f"{case}: seat acceleration, relative displacement, command",
                window_s=windows.get(case),
            )
        )
        first = next(iter(runs.values()))
        paths.append(
            plots.acceleration_spectra(
                out_dir / f"{case}-spectrum.png",
                fs,
                {"base": first["acc_base"], **acc},
                f"{case}: seat acceleration spectrum",
            )
        )
    labels = list(COMPARED)
    best = result.best_constant("random")
    labels_b = [*labels, f"best const ({best.current_a:g} A)"]
    metric_values = {
        name: [result.find("random", c).metrics[key] * scale for c in labels]
        + [best.metrics[key] * scale]
        for name, key, scale in (
            ("FW-RMS [m/s²]", "fw_rms", 1.0),
            ("VDV [m/s^1.75]", "vdv", 1.0),
            ("RMS_rd [mm]", "rms_rd", 1e3),
        )
    }
    paths.append(
        plots.metric_bars(
            out_dir / "random-metrics.png",
            labels_b,
            metric_values,
            "EM3 random input: ISO 2631-1 metrics",
        )
    )
    return paths
