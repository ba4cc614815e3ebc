"""Check the predictive law's claims against the best constant current, seed by seed.

For each seed and case (EM class, seated mass) it simulates ``mpc`` and every constant
current of ``seatctl compare`` (60 s, default plant, estimator and sensor noise in the
loop) and prints FW-RMS and VDV of ``mpc`` against the best constant current, then the
claims of docs/controllers.md ("The predictive law") with their verdicts::

    python tools/mpc_claims.py --seeds 2 3             # about 2 min per seed here
    python tools/mpc_claims.py --seeds 4 --cases em3:60 --set controller.mpc_horizon_s=0.5

Exit code 0; with ``--check``, 1 when a claim failed on a seed. docs/controllers.md's
table is this tool's output, rewritten by ``python tools/refresh_docs.py --match
mpc_claims``.
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

#: Cases of the claims: every class at 50, 80 and 110 kg, and EM1/EM3 at the default 60 kg.
DEFAULT_CASES: tuple[tuple[str, float], ...] = (
    *((f"em{i}", m) for i in range(1, 10) for m in (50.0, 80.0, 110.0)),
    ("em1", 60.0),
    ("em3", 60.0),
)

#: (case, FW-RMS at least this far below the best constant [%]).
GAIN_CLAIMS: tuple[tuple[tuple[str, float], float], ...] = (
    (("em3", 60.0), 2.0),
    (("em3", 110.0), 3.5),
    (("em1", 60.0), 1.0),
)
#: No class at 50, 80 or 110 kg more than this above the best constant [%], FW-RMS / VDV.
FW_RMS_LIMIT_PCT = 0.5
VDV_LIMIT_PCT = 3.0


@dataclass(frozen=True, slots=True)
class CaseResult:
    """mpc against the best constant current on one case and seed."""

    excitation: str
    mass_kg: float
    seed: int
    best_current_a: float
    best_fw_rms: float
    best_vdv: float
    fw_rms: float
    vdv: float

    @property
    def fw_rms_pct(self) -> float:
        """FW-RMS of mpc against the best constant [%] (negative: below it)."""
        return 100.0 * (self.fw_rms / self.best_fw_rms - 1.0)

    @property
    def vdv_pct(self) -> float:
        """VDV of mpc against that of the best constant [%]."""
        return 100.0 * (self.vdv / self.best_vdv - 1.0)


def _case_overrides(excitation: str, mass_kg: float, seed: int, sets: list[str]) -> list[str]:
    """The overrides of one case: its excitation, mass and seed, then the user's."""
    return [f"excitation.name={excitation}", f"plant.mass_kg={mass_kg}",
            "excitation.duration_s=60", f"excitation.seed={seed}", *sets]  # fmt: skip


def run_case(excitation: str, mass_kg: float, seed: int, sets: list[str]) -> CaseResult:
    """Simulate mpc and the constant currents on one case.

    Parameters
    ----------
    excitation, mass_kg, seed
        The case: EM class, seated mass [kg], excitation seed.
    sets
        Extra ``KEY=VALUE`` overrides for every run of the case (``controller.mpc_*``
        keys change only the mpc run; plant or watchdog keys change the constants' too,
        so that both ride the same seat).
    """
    from seatctl.config import load_config
    from seatctl.kernels.simulation import simulate
    from seatctl.studies.comparison import constant_currents

    base = _case_overrides(excitation, mass_kg, seed, sets)
    law_config = load_config(None, [*base, "controller.name=mpc"])
    constants = {
        i: simulate(
            load_config(
                None, [*base, "controller.name=passive", f"controller.passive_current_a={i}"]
            )
        ).metrics
        for i in constant_currents(law_config)
    }
    best = min(constants, key=lambda i: constants[i].fw_rms)
    law = simulate(law_config).metrics
    return CaseResult(
        excitation, mass_kg, seed, best, constants[best].fw_rms, constants[best].vdv,
        law.fw_rms, law.vdv,
    )  # fmt: skip


def verdicts(results: list[CaseResult]) -> list[tuple[str, bool]]:
    """Each claim, with whether it held on every seed of ``results``.

    Parameters
    ----------
    results
        The cases run, any seeds.
    """
    out: list[tuple[str, bool]] = []
    for case, gain_pct in GAIN_CLAIMS:
        found = [r for r in results if (r.excitation, r.mass_kg) == case]
        if found:
            worst_pct = max(r.fw_rms_pct for r in found)
            out.append((f"{case[0]} {case[1]:.0f} kg at least {gain_pct} % below "
                        f"(worst seed {worst_pct:+.2f} %)", worst_pct <= -gain_pct))  # fmt: skip
    swept = [r for r in results if r.mass_kg in (50.0, 80.0, 110.0)]
    if swept:
        worst = max(swept, key=lambda r: r.fw_rms_pct)
        ok = worst.fw_rms_pct <= FW_RMS_LIMIT_PCT
        out.append((f"no class at 50/80/110 kg above +{FW_RMS_LIMIT_PCT} % (worst "
                    f"{worst.excitation} {worst.mass_kg:.0f} kg seed {worst.seed} "
                    f"{worst.fw_rms_pct:+.2f} %)", ok))  # fmt: skip
        worst = max(swept, key=lambda r: r.vdv_pct)
        out.append((f"no VDV at 50/80/110 kg above +{VDV_LIMIT_PCT} % (worst "
                    f"{worst.excitation} {worst.mass_kg:.0f} kg seed {worst.seed} "
                    f"{worst.vdv_pct:+.2f} %)", worst.vdv_pct <= VDV_LIMIT_PCT))  # fmt: skip
    return out


def _parse_case(text: str) -> tuple[str, float]:
    name, _, mass = text.partition(":")
    try:
        return name, float(mass)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected CLASS:MASS_KG, e.g. em3:60") from None


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a whole number of at least 1")
    return value


def _check_cases(
    parser: argparse.ArgumentParser, jobs: list[tuple[str, float, int, list[str]]]
) -> None:
    """Refuse a bad case or override before any worker starts (exit 2, naming the key)."""
    from seatctl.config import load_config
    from seatctl.errors import ConfigError

    for excitation, mass_kg, seed, sets in jobs:
        try:
            load_config(None, [*_case_overrides(excitation, mass_kg, seed, sets),
                               "controller.name=mpc"])  # fmt: skip
        except ConfigError as error:
            parser.error(str(error))


def main(argv: list[str] | None = None) -> int:
    """Run the cases, print them and the claims.

    Parameters
    ----------
    argv
        Command-line arguments (default ``sys.argv[1:]``).
    """
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[2, 3])
    parser.add_argument("--cases", type=_parse_case, nargs="+", default=list(DEFAULT_CASES),
                        metavar="CLASS:MASS_KG")  # fmt: skip
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override for every run of a case, may repeat")  # fmt: skip
    parser.add_argument("--workers", type=_positive_int, default=2)
    parser.add_argument("--check", action="store_true", help="exit 1 when a claim failed")
    args = parser.parse_args(argv)
    jobs = [(e, m, s, args.set) for s in args.seeds for e, m in args.cases]
    _check_cases(parser, jobs)
    results: list[CaseResult] = []
    print("| seed | case | best constant | its FW-RMS | mpc | against it | VDV against it |")
    print("|---|---|---|---|---|---|---|")
    with ProcessPoolExecutor(args.workers) as pool:
        for r in pool.map(run_case, *zip(*jobs, strict=True)):
            results.append(r)
            print(f"| {r.seed} | {r.excitation.upper()} {r.mass_kg:.0f} kg "
                  f"| {r.best_current_a:g} A | {r.best_fw_rms:.4f} | {r.fw_rms:.4f} "
                  f"| {r.fw_rms_pct:+.2f} % | {r.vdv_pct:+.2f} % |", flush=True)  # fmt: skip
    held = verdicts(results)
    print()
    for text, ok in held:
        print(f"- {'holds' if ok else 'FAILS'}: {text}")
    return 1 if args.check and not all(ok for _, ok in held) else 0


if __name__ == "__main__":
    sys.exit(main())
