"""A probe record in closed form: known motion, known actuator, the seat's acceleration.

Independent of the simulator: the relative motion is prescribed analytically (a 2 Hz
harmonic with a 6 Hz overtone), the damper's actual current follows the commanded one
after a transport delay of whole ticks and an exact first-order step response per held
tick, and the seat's acceleration is the equation of motion of docs/design.md 4.4 written out
here from the paper's tanh damper and the polynomial air spring.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from seatctl.config import load_config
from seatctl.kernels.model.geometry import force_ratios

PERIOD_S = 0.001


def telegraph(n: int, seed: int, i_max_a: float = 2.0) -> NDArray[np.float64]:
    """0 / i_max_a levels with holds of 30 to 180 ms (a different generator from the tool's)."""
    rng = np.random.default_rng(seed + 12345)
    out = np.zeros(n)
    k, level = 500, i_max_a
    while k < n:
        hold = int(rng.integers(30, 181))
        out[k : k + hold] = level
        k += hold
        level = i_max_a - level
    return out


def actual_current(
    command_a: NDArray[np.float64], delay_ticks: int, lag_s: float
) -> NDArray[np.float64]:
    """The coil's current at the start of each tick (the sample instant)."""
    decay = math.exp(-PERIOD_S / lag_s) if lag_s > 0 else 0.0
    out = np.zeros(len(command_a))
    current = 0.0
    for j in range(1, len(command_a)):
        # Over tick j - 1 the coil saw the command written delay_ticks earlier.
        src = j - 1 - delay_ticks
        held = command_a[src] if src >= 0 else 0.0
        current = decay * current + (1.0 - decay) * held
        out[j] = current
    return out


def record(
    delay_s: float,
    lag_s: float,
    *,
    seconds: float = 12.0,
    seed: int = 3,
    noise: float = 1.0,
) -> dict[str, NDArray[np.float64]]:
    """Arrays ``acc_seat, acc_base, rel_disp, command_a`` of a synthetic probe record."""
    cfg = load_config()
    ratios = force_ratios(cfg.plant.geometry)
    r_s, r_d = ratios.r_s, ratios.r_d
    sp, dp = cfg.plant.spring, cfg.plant.damper
    mass = 72.0  # not the config's: the fit must not need it
    n = round(seconds / PERIOD_S)
    t = np.arange(n) * PERIOD_S
    w = 2 * math.pi * 2.0
    q = 0.004 * np.sin(w * t) + 0.0008 * np.sin(3 * w * t + 0.4)
    qd = 0.004 * w * np.cos(w * t) + 0.0008 * 3 * w * np.cos(3 * w * t + 0.4)
    qdd = -0.004 * w**2 * np.sin(w * t) - 0.0008 * 9 * w**2 * np.sin(3 * w * t + 0.4)
    command = telegraph(n, seed)
    i_a = actual_current(command, round(delay_s / PERIOD_S), lag_s)
    xs, vs = r_s * q, r_s * qd
    f_spring = sp.k1_n_m * xs + sp.k2_n_m2 * xs**2 + sp.k3_n_m3 * xs**3 + sp.c_r_ns_m * vs
    xd, vd = r_d * q, r_d * qd
    nn = vd + dp.k * xd
    mm = np.tanh(dp.alpha3 * nn)
    f_damper = (dp.k1 * i_a + dp.b1) * mm + (dp.k2 * i_a + dp.b2) * nn + dp.f0
    acc_seat = -(r_s * f_spring + r_d * f_damper) / mass
    acc_base = acc_seat - qdd
    rng = np.random.default_rng(seed)
    return {
        "acc_seat": acc_seat + noise * 0.02 * rng.standard_normal(n),
        "acc_base": acc_base + noise * 0.02 * rng.standard_normal(n),
        "rel_disp": q + noise * 5e-5 * rng.standard_normal(n),
        "command_a": command,
    }


def damper_shape() -> dict[str, float]:
    """``r_d``, ``alpha3_s_m`` and ``k_1_s`` of the default config, for the fit."""
    cfg = load_config()
    return {
        "r_d": force_ratios(cfg.plant.geometry).r_d,
        "alpha3_s_m": cfg.plant.damper.alpha3,
        "k_1_s": cfg.plant.damper.k,
    }
