"""Typed, validated configuration built once from YAML plus ``--set`` overrides.

Every section is a frozen dataclass whose fields carry their allowed range or choices in
``metadata``; :func:`load_config` walks the YAML mapping against that schema, so an unknown
key, a wrong type or an out-of-range value is refused with a :class:`ConfigError` naming
the dotted key and what is allowed. Nothing downstream ever sees a raw dict.
"""

from __future__ import annotations

import dataclasses
import math
import re
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, TypeVar

import yaml

from seatctl.errors import ConfigError, InputFileError
from seatctl.strict_yaml import DuplicateKeyError, MergeKeyError, parse_yaml
from seatctl.textfile import MAX_YAML_BYTES, read_user_text

#: Hard ceiling of the damper current; the watchdog enforces it whatever the config says.
I_MAX_HARD_LIMIT_A = 2.0

T = TypeVar("T")


def fld(
    default: Any,
    *,
    lo: float | None = None,
    hi: float | None = None,
    choices: tuple[str, ...] | None = None,
    lo_open: bool = False,
    doc: str = "",
) -> Any:
    """Declare a config field with its allowed range or choices.

    Parameters
    ----------
    default
        Value used when the YAML file does not set the key.
    lo, hi
        Inclusive bounds for numbers (``lo_open`` makes the lower bound exclusive).
    choices
        Allowed strings.
    doc
        One line shown in error messages and in the README's key table.
    """
    meta = {"lo": lo, "hi": hi, "choices": choices, "lo_open": lo_open, "doc": doc}
    if isinstance(default, (dict, list)) or dataclasses.is_dataclass(default):
        return field(default_factory=lambda: default, metadata=meta)
    return field(default=default, metadata=meta)


def section(cls: type[T]) -> type[T]:
    """Make ``cls`` a frozen, slotted config section."""
    return dataclass(frozen=True, slots=True)(cls)


@section
class GeometryConfig:
    """Scissor geometry at static equilibrium (paper Table 1)."""

    l_bc_m: float = fld(0.33, lo=0.0, lo_open=True, hi=10.0)
    l_bf_m: float = fld(0.14, lo=0.0, lo_open=True, hi=10.0)
    l_be_m: float = fld(0.21, lo=0.0, lo_open=True, hi=10.0)
    alpha_deg: float = fld(35.26, lo=0.0, hi=89.0)
    beta_deg: float = fld(81.24, lo=0.0, hi=180.0)
    gamma_deg: float = fld(39.60, lo=0.0, hi=180.0)
    theta_g_deg: float = fld(13.56, lo=-90.0, hi=90.0)
    phi_deg: float = fld(8.10, lo=-90.0, hi=90.0)
    mu: float = fld(0.1, lo=0.0, hi=1.0, doc="roller friction coefficient")


@section
class SpringConfig:
    """Air spring, modified Kelvin-Voigt model, axial (paper eq. 9)."""

    k1_n_m: float = fld(68.9e3, lo=0.0, hi=1e7)
    k2_n_m2: float = fld(50.1e3, lo=-1e8, hi=1e8)
    k3_n_m3: float = fld(8782.4e3, lo=-1e10, hi=1e10)
    k4_n: float = fld(
        35.0, lo=-1e5, hi=1e5, doc="static preload; balances the weight, not in the dynamics"
    )
    c_r_ns_m: float = fld(500.0, lo=0.0, hi=1e6)


@section
class DamperConfig:
    """MR damper hyperbolic-tangent model, axial (paper eq. 5-8; DESIGN.md 4.3)."""

    # A damper dissipates: no coefficient is negative (identify damper fits them >= 0).
    # The upper bounds are 100 times a heavy-vehicle MR damper's; what the simulator
    # can integrate at its step is checked on the whole config (config_stability).
    b1: float = fld(100.0, lo=0.0, hi=1e5, doc="N, tanh (friction-like) force at 0 A")
    k1: float = fld(446.6, lo=0.0, hi=1e5, doc="N/A, tanh force per ampere")
    b2: float = fld(1078.6, lo=0.0, hi=1e6, doc="N s/m, viscous coefficient at 0 A")
    k2: float = fld(223.3, lo=0.0, hi=1e6, doc="N s/(m A), viscous coefficient per ampere")
    alpha3: float = fld(30.0, lo=0.0, lo_open=True, hi=1e4, doc="s/m, tanh steepness")
    k: float = fld(3.0, lo=0.0, hi=1e4, doc="1/s, displacement weight in n = v + k x")
    f0: float = fld(5.0, lo=-1e5, hi=1e5, doc="N, force offset")
    inverse_guard: float = fld(
        1.0, lo=0.0, lo_open=True, hi=1e5, doc="N/A; |k1 m + k2 n| below this gives 0 A"
    )


@section
class PlantConfig:
    """The simulated seat: mass, actuator delay and lag, integration (DESIGN.md 4.4)."""

    mass_kg: float = fld(60.0, lo=20.0, hi=250.0)
    delay_s: float = fld(0.040, lo=0.0, hi=0.5, doc="transport delay tau_p")
    current_lag_s: float = fld(0.010, lo=0.0, hi=0.5, doc="coil time constant tau_mr; 0 = off")
    substeps: int = fld(4, lo=1, hi=256, doc="RK4 sub-steps per control tick")
    geometry: GeometryConfig = fld(GeometryConfig())
    spring: SpringConfig = fld(SpringConfig())
    damper: DamperConfig = fld(DamperConfig())


@section
class SensorsConfig:
    """Simulated sensor model: seeded white noise, bias and quantisation (DESIGN.md 4.5)."""

    # Up to twice the watchdog's default acceleration limit and the whole stroke: a
    # sensor worse than that is no sensor.
    noise_acc_seat_m_s2: float = fld(0.02, lo=0.0, hi=100.0)
    noise_acc_base_m_s2: float = fld(0.02, lo=0.0, hi=100.0)
    noise_rel_disp_m: float = fld(0.05e-3, lo=0.0, hi=0.1)
    bias_acc_seat_m_s2: float = fld(0.0, lo=-100.0, hi=100.0)
    bias_acc_base_m_s2: float = fld(0.0, lo=-100.0, hi=100.0)
    quant_acc_m_s2: float = fld(0.0, lo=0.0, hi=100.0, doc="0 = no quantisation")
    quant_rel_disp_m: float = fld(0.0, lo=0.0, hi=0.1, doc="0 = no quantisation")
    seed: int = fld(-1, lo=-1, doc="noise seed; -1 derives it from excitation.seed")


@section
class EstimatorConfig:
    """State estimator from the three channels (DESIGN.md 4.6)."""

    hp_corner_hz: float = fld(
        0.1, lo=0.0, lo_open=True, hi=2.0, doc="corner of the DC-blocking integrators"
    )
    rel_crossover_hz: float = fld(
        4.0, lo=0.0, lo_open=True, hi=100.0, doc="rel. velocity complementary crossover"
    )
    offset_window_s: float = fld(0.25, lo=0.0, hi=10.0, doc="seat at rest, offsets measured")


CONTROLLERS = ("passive", "skyhook", "abc", "abcc", "abcc-paper", "mpc")


@section
class ControllerConfig:
    """Controller choice and gains (paper 3.1-3.3; DESIGN.md 5)."""

    name: str = fld("abcc", choices=CONTROLLERS)
    passive_current_a: float = fld(0.0, lo=0.0, hi=I_MAX_HARD_LIMIT_A)
    i_min_a: float = fld(
        0.2, lo=0.0, hi=I_MAX_HARD_LIMIT_A, doc="bias current of the backstepping laws"
    )
    # Gains: 50 times the tune search's top (200), 1000 times the paper's 10; the law's
    # forces stay finite and the inverse model clamps what it asks for.
    k1: float = fld(30.0, lo=0.0, lo_open=True, hi=1e4, doc="paper: 10")
    k2: float = fld(30.0, lo=0.0, lo_open=True, hi=1e4, doc="paper: 10")
    r: float = fld(0.001, lo=0.0, hi=10.0, doc="adaptation gain")
    mass_min_kg: float = fld(50.0, lo=1.0, hi=1000.0)
    mass_max_kg: float = fld(110.0, lo=1.0, hi=1000.0)
    mass_init_kg: float = fld(80.0, lo=1.0, hi=1000.0)
    tau_c_s: float = fld(0.100, lo=0.0, hi=0.5, doc="compensator window tau_c; paper: 0.04")
    backoff_start_hz: float = fld(
        3.5,
        lo=0.0,
        lo_open=True,
        hi=5000.0,
        doc="abcc: relative-motion frequency where it backs off; <= Nyquist of the tick",
    )
    backoff_end_hz: float = fld(
        5.0,
        lo=0.0,
        lo_open=True,
        hi=5000.0,
        doc="abcc: frequency at which it has backed off to 0 A; <= Nyquist of the tick",
    )
    backoff_window_s: float = fld(
        1.0, lo=0.01, hi=100.0, doc="abcc: averaging time of that frequency"
    )
    predict_filter_hz: float = fld(
        100.0, lo=0.1, hi=1e6, doc="abcc: low-pass of the accelerations it predicts with"
    )
    # 1e6 A/s takes 2 A away within two microseconds: no limit at any tick rate.
    release_rate_a_s: float = fld(
        12.0,
        lo=0.0,
        hi=1e6,
        doc="abcc: fastest fall of its current in A/s while not backed off; 0 = off",
    )
    release_rate_backoff_a_s: float = fld(
        100.0, lo=0.0, hi=1e6, doc="abcc: added to release_rate_a_s in proportion to the back-off"
    )
    abcc_theta: str = fld(
        "identified",
        choices=("identified", "adaptive"),
        doc="abcc: theta^ = 1/M^ from the mass identification, or the paper's adaptation",
    )
    backoff_mass_ref_kg: float = fld(
        0.0,
        lo=0.0,
        hi=1000.0,
        doc="abcc: back-off frequencies scale by sqrt(this / M^); 0 = no scaling",
    )
    passive_gate: bool = fld(
        True, doc="abcc: back off to 0 A where a model of the free seat rides better"
    )
    passive_gate_window_s: float = fld(
        4.0, lo=0.1, hi=600.0, doc="abcc: averaging time of that comparison"
    )
    passive_gate_decide_s: float = fld(
        1.0, lo=0.0, hi=600.0, doc="abcc: time after a reset before the gate may close"
    )
    passive_gate_start: float = fld(
        0.95, lo=0.0, hi=10.0, doc="abcc: free/held r.m.s. ratio where the gate starts to close"
    )
    passive_gate_end: float = fld(
        0.88, lo=0.0, hi=10.0, doc="abcc: ratio at which it is closed (0 A)"
    )
    mass_forget_s: float = fld(
        30.0, lo=1.0, hi=3600.0, doc="memory of the seated-mass least squares"
    )
    mass_band_low_hz: float = fld(
        0.5, lo=0.0, lo_open=True, hi=10.0, doc="mass identification band-pass, lower corner"
    )
    mass_band_high_hz: float = fld(
        10.0, lo=0.0, lo_open=True, hi=100.0, doc="mass identification band-pass, upper corner"
    )
    mass_min_excitation_m_s2: float = fld(
        0.05, lo=0.0, lo_open=True, hi=10.0, doc="band-passed seat acc. r.m.s. below which M^ holds"
    )
    model_delay_s: float = fld(
        -1.0, lo=-1.0, hi=0.5, doc="actuator transport delay the laws assume; -1 = plant.delay_s"
    )
    model_lag_s: float = fld(
        -1.0, lo=-1.0, hi=0.5, doc="coil time constant the laws assume; -1 = plant.current_lag_s"
    )
    mpc_block_s: float = fld(
        0.010, lo=0.001, hi=0.1, doc="mpc: plan block, decision period and road sample time"
    )
    mpc_blocks: int = fld(3, lo=1, hi=10, doc="mpc: blocks per plan")
    mpc_levels: int = fld(5, lo=2, hi=5, doc="mpc: currents per block, 0 to I_max evenly")
    mpc_horizon_s: float = fld(
        0.50, lo=0.01, hi=2.0, doc="mpc: how far the score looks past the plan reaching the coil"
    )
    mpc_steps_per_tick: int = fld(
        0,
        lo=0,
        hi=1000000,
        doc="mpc: model steps its search may take per tick; 0 = enough for the whole walk",
    )
    mpc_ar_order: int = fld(24, lo=1, hi=64, doc="mpc: order of the road's AR model")
    mpc_ar_window_s: float = fld(10.0, lo=0.5, hi=120.0, doc="mpc: AR least-squares window")
    mpc_ar_refit_s: float = fld(0.5, lo=0.01, hi=60.0, doc="mpc: AR refit period")
    mpc_gate_horizon_s: float = fld(
        0.10, lo=0.0, lo_open=True, hi=2.0, doc="mpc: how far ahead the AR model scores itself"
    )
    mpc_gate_window_s: float = fld(4.0, lo=0.1, hi=600.0, doc="mpc: averaging time of that score")
    mpc_gate_ratio: float = fld(
        0.4,
        lo=0.0,
        hi=10.0,
        doc="mpc: forecast error/signal mean-square ratio above which it falls back",
    )
    # Reference model (paper 3.1): dead bands and scales of the seat stroke, rates and
    # cut-offs; whether they suit the tick is checked on the whole config.
    l1: float = fld(0.05, lo=0.0, hi=1.0)
    l2: float = fld(0.03, lo=1e-3, hi=1.0)
    n1: float = fld(0.005, lo=0.0, hi=1.0)
    n2: float = fld(0.02, lo=1e-3, hi=1.0)
    d1: float = fld(200.0, lo=0.0, lo_open=True, hi=1e4)
    d2: float = fld(200.0, lo=0.0, lo_open=True, hi=1e4)
    c1: float = fld(0.02, lo=0.0, hi=1e3)
    c2: float = fld(0.1, lo=0.0, hi=1e3)
    eps10_hz: float = fld(0.3, lo=0.0, lo_open=True, hi=100.0, doc="paper: 1.0")
    eps20_hz: float = fld(2.0, lo=0.0, lo_open=True, hi=100.0)

    def validate(self, prefix: str) -> None:
        if not self.mass_min_kg < self.mass_max_kg:
            raise ConfigError(
                f"{prefix}.mass_min_kg", "must be below mass_max_kg", f"< {self.mass_max_kg}"
            )
        if not self.backoff_start_hz < self.backoff_end_hz:
            raise ConfigError(
                f"{prefix}.backoff_end_hz",
                "must be above backoff_start_hz",
                f"> {self.backoff_start_hz}",
            )
        if not self.mass_band_low_hz < self.mass_band_high_hz:
            raise ConfigError(
                f"{prefix}.mass_band_high_hz",
                "must be above mass_band_low_hz",
                f"> {self.mass_band_low_hz}",
            )
        if not self.passive_gate_end < self.passive_gate_start:
            raise ConfigError(
                f"{prefix}.passive_gate_end",
                "must be below passive_gate_start",
                f"< {self.passive_gate_start}",
            )
        for key in ("model_delay_s", "model_lag_s"):
            if getattr(self, key) < 0.0 and getattr(self, key) != -1.0:
                raise ConfigError(f"{prefix}.{key}", "must be -1 or a time", "-1, or 0 to 0.5")
        if not self.mass_min_kg <= self.mass_init_kg <= self.mass_max_kg:
            raise ConfigError(
                f"{prefix}.mass_init_kg",
                "outside the mass bounds",
                f"{self.mass_min_kg} to {self.mass_max_kg}",
            )


EXCITATIONS = (
    "harmonic",
    "sweep",
    "bump",
    "em1",
    "em2",
    "em3",
    "em4",
    "em5",
    "em6",
    "em7",
    "em8",
    "em9",
)


@section
class ExcitationConfig:
    """Base excitation (DESIGN.md 6); ``name`` may also be ``file:PATH``."""

    name: str = fld("em3", doc="harmonic, sweep, bump, em1..em9 or file:PATH")
    seed: int = fld(1, lo=0)
    duration_s: float = fld(60.0, lo=0.0, lo_open=True, hi=86400.0)
    amplitude_m: float = fld(0.008, lo=0.0, hi=0.1)
    frequency_hz: float = fld(2.0, lo=0.0, lo_open=True, hi=100.0)
    sweep_start_hz: float = fld(0.1, lo=0.0, lo_open=True, hi=100.0)
    sweep_end_hz: float = fld(5.0, lo=0.0, lo_open=True, hi=100.0)
    bump_height_m: float = fld(0.010, lo=0.0, hi=0.2)
    bump_start_s: float = fld(1.38, lo=0.0, hi=86400.0)
    bump_width_s: float = fld(0.40, lo=0.0, lo_open=True, hi=86400.0)
    taper_s: float = fld(0.5, lo=0.0, hi=86400.0, doc="cosine taper at each end of random signals")

    def validate(self, prefix: str) -> None:
        if self.name.startswith("file:"):
            if len(self.name) <= len("file:"):
                raise ConfigError(f"{prefix}.name", "file: needs a path", "file:PATH")
        elif self.name not in EXCITATIONS:
            raise ConfigError(
                f"{prefix}.name", f"unknown excitation '{self.name}'", (*EXCITATIONS, "file:PATH")
            )


@section
class MetricsConfig:
    """Evaluation window and metric options (DESIGN.md 7)."""

    skip_s: float = fld(2.0, lo=0.0, hi=86400.0, doc="start-up transient left out of every metric")
    mtvv_window_s: float = fld(1.0, lo=0.0, lo_open=True, hi=3600.0)


@section
class WatchdogConfig:
    """Between controller and amplifier, in every mode (DESIGN.md 8)."""

    i_max_a: float = fld(2.0, lo=0.0, hi=I_MAX_HARD_LIMIT_A, doc="never above 2.0 A")
    stale_age_s: float = fld(
        0.005, lo=1e-4, hi=1.0, doc="newest sample older than this (host clock) -> 0 A"
    )
    stall_periods: int = fld(
        10, lo=2, hi=100000, doc="loop this many periods behind its plan -> 0 A, restart"
    )
    rearm_ticks: int = fld(20, lo=1, hi=100000)
    acc_limit_m_s2: float = fld(50.0, lo=0.0, lo_open=True, hi=1000.0, doc="up to 100 g")
    rel_disp_limit_m: float = fld(0.075, lo=0.0, lo_open=True, hi=1.0, doc="seat stroke, each way")
    overrun_limit: int = fld(10, lo=1, hi=100000, doc="consecutive overruns to safe state")


@section
class RuntimeConfig:
    """Scheduler and process settings (DESIGN.md 8)."""

    period_s: float = fld(0.001, lo=1e-4, hi=0.1)
    clock: str = fld("real", choices=("real", "virtual"))
    pacing: str = fld("clock", choices=("clock", "input"))
    spin_s: float = fld(0.0002, lo=0.0, hi=0.01, doc="busy-wait tail before each deadline")
    rt_priority: int = fld(0, lo=0, hi=99, doc="SCHED_FIFO priority; 0 = leave as is")
    cpu: int = fld(-1, lo=-1, doc="CPU to pin the loop to; -1 = any")
    lock_memory: bool = fld(False)
    freeze_gc: bool = fld(True)
    status_interval_s: float = fld(5.0, lo=0.1, hi=86400.0)
    input_timeout_s: float = fld(0.005, lo=1e-4, hi=1.0, doc="input pacing: sample timeout")
    telemetry_socket: str = fld(
        "auto",
        doc="Unix socket serving live telemetry to local subscribers (seatctl scope); "
        "auto = $RUNTIME_DIRECTORY, /run/seatctl, $XDG_RUNTIME_DIR or /tmp/seatctl-UID; "
        "empty = off",
    )


@section
class RecorderConfig:
    """HDF5 recorder (DESIGN.md 8)."""

    flush_interval_s: float = fld(0.5, lo=0.01, hi=1.0)


@section
class UdpConfig:
    """Speedgoat-style UDP link (DESIGN.md 10)."""

    bind: str = fld("127.0.0.1:25001", doc="host:port this daemon listens on")
    peer: str = fld("127.0.0.1:25000", doc="host:port of the target; nobody else is heard")
    auth_key_file: str = fld(
        "", doc="file holding the link's HMAC key (owner-only, >= 16 bytes); empty = no auth"
    )


@section
class CanConfig:
    """Amplifier board on CAN (DESIGN.md 10)."""

    interface: str = fld("virtual", doc="python-can interface name (socketcan, virtual, ...)")
    channel: str = fld("seatctl0")
    bitrate: int = fld(1000000, lo=10000, hi=8000000)
    dbc: str = fld("", doc="DBC file; empty = the packaged configs/seatctl.dbc")
    host: str = fld("127.0.0.1", doc="socketcand server host (interface socketcand only)")
    port: int = fld(29536, lo=1, hi=65535, doc="socketcand server port (socketcand only)")
    send_timeout_s: float = fld(
        0.001, lo=0.0, hi=0.1, doc="setpoint send timeout; a late frame faults the link"
    )


@section
class SerialConfig:
    """USB-serial DAC board (DESIGN.md 10)."""

    port: str = fld("/dev/ttyUSB0")
    baudrate: int = fld(921600, lo=9600, hi=12000000)


#: Largest stage transconductance [A/V]: the links carry the input voltage in 1 mV steps,
#: and half a step must move the coil current by at most 1 mA.
TRANSCONDUCTANCE_MAX_A_V = 2.0
#: The OPA549's supply is at most +/-30 V; no input voltage beyond it means anything.
AMPLIFIER_VOLTS_LIMIT_V = 30.0


@section
class AmplifierConfig:
    """OPA549 power amplifier behind the far end's DAC (DESIGN.md 10).

    The whole-config check that these keys map every voltage the driver can emit into
    [0, ``watchdog.i_max_a``] is :func:`drivers.opa549.check_stage`, run by
    :meth:`Config.validate`.
    """

    transconductance_a_v: float = fld(
        0.5, lo=0.01, hi=TRANSCONDUCTANCE_MAX_A_V, doc="amps per input volt of the stage"
    )
    offset_v: float = fld(
        0.0,
        lo=-AMPLIFIER_VOLTS_LIMIT_V,
        hi=AMPLIFIER_VOLTS_LIMIT_V,
        doc="input volts at 0 A; within v_min..v_max",
    )
    v_min: float = fld(
        -10.0,
        lo=-AMPLIFIER_VOLTS_LIMIT_V,
        hi=AMPLIFIER_VOLTS_LIMIT_V,
        doc="lowest voltage the far end's DAC can put on the amplifier input",
    )
    v_max: float = fld(
        10.0,
        lo=-AMPLIFIER_VOLTS_LIMIT_V,
        hi=AMPLIFIER_VOLTS_LIMIT_V,
        doc="highest voltage the far end's DAC can put on the amplifier input",
    )
    status_timeout_s: float = fld(
        0.010,
        lo=0.002,
        hi=0.05,
        doc="oldest far-end status accepted, and longest the far end may take to confirm E/S",
    )

    def validate(self, prefix: str) -> None:
        if not self.v_min < self.v_max:
            raise ConfigError(f"{prefix}.v_min", "must be below v_max", f"< {self.v_max}")


@section
class BackendConfig:
    """Which HAL backend the daemon uses and its transport settings."""

    name: str = fld("sim", doc="a registered backend (see `seatctl run --backend help`)")
    udp: UdpConfig = fld(UdpConfig())
    can: CanConfig = fld(CanConfig())
    serial: SerialConfig = fld(SerialConfig())
    amplifier: AmplifierConfig = fld(AmplifierConfig())


@section
class BoundConfig:
    """The clairvoyant bound (``seatctl bound``): plan resolution and search budget."""

    block_s: float = fld(
        0.005, lo=0.0, lo_open=True, hi=1.0, doc="plan step: whole runtime.period_s ticks"
    )
    max_iterations: int = fld(400, lo=1, hi=100000, doc="L-BFGS-B iterations per refinement")
    screen_iterations: int = fld(
        20, lo=0, hi=100000, doc="iterations every start plan gets before the best is refined"
    )
    tolerance: float = fld(
        1e-5, lo=0.0, hi=0.1, doc="relative FW-RMS progress over 10 iterations ending a search"
    )


@section
class Config:
    """The whole resolved configuration."""

    plant: PlantConfig = fld(PlantConfig())
    sensors: SensorsConfig = fld(SensorsConfig())
    estimator: EstimatorConfig = fld(EstimatorConfig())
    controller: ControllerConfig = fld(ControllerConfig())
    excitation: ExcitationConfig = fld(ExcitationConfig())
    metrics: MetricsConfig = fld(MetricsConfig())
    watchdog: WatchdogConfig = fld(WatchdogConfig())
    runtime: RuntimeConfig = fld(RuntimeConfig())
    recorder: RecorderConfig = fld(RecorderConfig())
    backend: BackendConfig = fld(BackendConfig())
    bound: BoundConfig = fld(BoundConfig())

    def validate(self, prefix: str) -> None:
        # The amplifier's keys are only safe together with the current limit: the stage
        # check lives with the driver that emits the voltages (imported here, not at the
        # top, because the drivers import this module).
        from drivers.opa549 import check_stage

        where = f"{prefix}.backend.amplifier" if prefix else "backend.amplifier"
        check_stage(self.backend.amplifier, self.watchdog.i_max_a, where)
        # Rates against time steps need keys of several sections at once.
        from seatctl.config_stability import check_step_stability

        check_step_stability(self)


DEFAULT_CONFIG_NAME = "paper.yaml"


def _configs_dir() -> Path:
    # Installed, configs/ is the package seatctl.configs; run from a source checkout (the
    # checkout's folder first on sys.path) it is the configs/ folder beside seatctl/.
    try:
        return Path(str(resources.files("seatctl.configs")))
    except ModuleNotFoundError:
        return Path(__file__).resolve().parent.parent / "configs"


def default_config_path() -> Path:
    """Path of the packaged default config (``configs/paper.yaml``)."""
    return _configs_dir() / DEFAULT_CONFIG_NAME


def packaged_file(name: str) -> Path:
    """Path of a file shipped in ``configs/`` (a DBC file, an example config)."""
    return _configs_dir() / name


def _resolved_hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


_FLOAT_TEXT = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+", re.ASCII)


def _coerce(key: str, value: Any, kind: Any, meta: Mapping[str, Any]) -> Any:
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(key, f"expected true or false, got {value!r}", "true, false")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(key, f"expected an integer, got {value!r}", _range_text(meta))
        number: float = value
    elif kind is float:
        if isinstance(value, str) and _FLOAT_TEXT.fullmatch(value.strip()):
            value = float(value)  # YAML 1.1 reads 1e6 (no dot) as a string
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(key, f"expected a number, got {value!r}", _range_text(meta))
        number = float(value)
        if not math.isfinite(number):
            raise ConfigError(key, f"expected a finite number, got {value!r}", _range_text(meta))
        value = number
    elif kind is str:
        if not isinstance(value, str):
            raise ConfigError(key, f"expected a string, got {value!r}", _choices_text(meta))
        choices = meta.get("choices")
        if choices and value not in choices:
            raise ConfigError(key, f"unknown value '{value}'", choices)
        return value
    else:  # pragma: no cover - schema error, not user error
        raise TypeError(f"unsupported config type {kind!r} for {key}")
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None and (number < lo or (meta.get("lo_open") and number == lo)):
        raise ConfigError(key, f"{value} is out of range", _range_text(meta))
    if hi is not None and number > hi:
        raise ConfigError(key, f"{value} is out of range", _range_text(meta))
    return value


def _range_text(meta: Mapping[str, Any]) -> str:
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is None and hi is None:
        return "any finite number"
    if hi is None:
        return f"{'>' if meta.get('lo_open') else '>='} {lo}"
    if lo is None:
        return f"<= {hi}"
    return f"{lo}{' (exclusive)' if meta.get('lo_open') else ''} to {hi}"


def _choices_text(meta: Mapping[str, Any]) -> str | None:
    choices = meta.get("choices")
    return ", ".join(choices) if choices else None


def build_section(cls: type[T], raw: Any, prefix: str) -> T:
    """Build the dataclass ``cls`` from the mapping ``raw``, validating every key.

    Parameters
    ----------
    cls
        A config section dataclass.
    raw
        The YAML mapping for it (missing keys take their defaults).
    prefix
        Dotted path of the section, for error messages.

    Raises
    ------
    ConfigError
        On an unknown key, a wrong type or a value out of range.
    """
    if raw is None:
        raw = {}
    if not isinstance(raw, Mapping):
        raise ConfigError(
            prefix or "<top level>", f"expected a mapping, got {raw!r}", "a mapping of keys"
        )
    hints = _resolved_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    for key in raw:
        if key not in fields:
            where = f"{prefix}.{key}" if prefix else str(key)
            raise ConfigError(where, "unknown key", fields)
    values: dict[str, Any] = {}
    for name, f in fields.items():
        key = f"{prefix}.{name}" if prefix else name
        kind = hints[name]
        if dataclasses.is_dataclass(kind):
            values[name] = build_section(kind, raw.get(name), key)  # type: ignore[arg-type]
        elif name in raw:
            values[name] = _coerce(key, raw[name], kind, f.metadata)
    obj = cls(**values)
    validate = getattr(obj, "validate", None)
    if validate is not None:
        validate(prefix)
    return obj


def parse_override(text: str) -> tuple[list[str], Any]:
    """Split ``KEY=VALUE`` into a dotted path and a YAML-parsed value."""
    if "=" not in text:
        raise ConfigError(text, "an override must look like KEY=VALUE", "dotted.key=value")
    key, _, value_text = text.partition("=")
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise ConfigError(key or text, "empty key in override", "dotted.key=value")
    try:
        value = parse_yaml(value_text) if value_text.strip() else ""
    except yaml.YAMLError as exc:
        raise ConfigError(key, f"cannot parse value {value_text!r}: {exc}") from exc
    return key.split("."), value


def apply_override(raw: dict[str, Any], path: list[str], value: Any) -> None:
    """Set ``raw[path[0]]...[path[-1]] = value``, checking each step against the schema."""
    cls: type = Config
    node = raw
    for depth, part in enumerate(path):
        fields = {f.name: f for f in dataclasses.fields(cls)}
        dotted = ".".join(path[: depth + 1])
        if part not in fields:
            raise ConfigError(dotted, "unknown key", fields)
        kind = _resolved_hints(cls)[part]
        last = depth == len(path) - 1
        if last:
            if dataclasses.is_dataclass(kind):
                raise ConfigError(
                    dotted, "is a section, not a value", [f.name for f in dataclasses.fields(kind)]
                )
            node[part] = value
            return
        if not dataclasses.is_dataclass(kind):
            raise ConfigError(dotted, "is a value, not a section")
        child = node.get(part)
        if child is None:
            child = {}
            node[part] = child
        elif not isinstance(child, dict):
            raise ConfigError(dotted, f"expected a mapping, got {child!r}")
        node = child
        cls = kind  # type: ignore[assignment]


def resolve_config_path(path: Path) -> Path:
    """``path`` itself, or the packaged config of that name (``rig-udp.yaml``, or
    ``configs/rig-udp.yaml`` from outside a checkout) when no such file exists here."""
    if path.exists():
        return path
    for name in (path.name, f"{path.name}.yaml"):
        packaged = packaged_file(name)
        if packaged.is_file():
            return packaged
    return path


def read_yaml(path: Path, option: str = "--config") -> dict[str, Any]:
    """Read a YAML config file into a mapping, refusing anything else.

    Parameters
    ----------
    path
        The file (or the name of a packaged config, see :func:`resolve_config_path`).
    option
        The command-line option that named it, for error messages (``--params``).

    Raises
    ------
    ConfigError
        Keyed by ``option`` when the file is not a regular UTF-8 file of at most
        :data:`~seatctl.textfile.MAX_YAML_BYTES`, not valid YAML or not a mapping; keyed
        by the dotted key when a mapping holds a key twice (with both lines).
    """
    path = resolve_config_path(path)
    try:
        text = read_user_text(path, max_bytes=MAX_YAML_BYTES, what="a YAML config file")
    except InputFileError as exc:
        raise ConfigError(option, f"{path}: {exc.problem}") from exc
    try:
        data = parse_yaml(text, str(path))
    except DuplicateKeyError as exc:
        raise ConfigError(exc.key_path, f"{exc.problem} in {path}", "each key once") from exc
    except MergeKeyError as exc:
        raise ConfigError(exc.key_path, f"{exc.problem} in {path}") from exc
    except yaml.YAMLError as exc:
        raise ConfigError(option, f"{path} is not valid YAML: {exc}") from exc
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(option, f"{path} must hold a mapping at the top level")
    return data


def load_config(path: str | Path | None = None, overrides: list[str] | None = None) -> Config:
    """Load, override and validate a configuration.

    Parameters
    ----------
    path
        YAML file; ``None`` loads the packaged ``configs/paper.yaml``.
    overrides
        ``KEY=VALUE`` strings (dotted keys), applied after the file.

    Returns
    -------
    Config
        The validated configuration.

    Raises
    ------
    ConfigError
        Naming the key and what is allowed.
    """
    raw = read_yaml(Path(path) if path is not None else default_config_path())
    for text in overrides or []:
        keys, value = parse_override(text)
        apply_override(raw, keys, value)
    return build_section(Config, raw, "")


def evaluation_skip_s(config: Config) -> float:
    """Start of the metrics window [s]: ``metrics.skip_s``, or 0 for a bump that starts
    inside it (the seat starts at rest, so a bump has no start-up transient to skip and the
    window must hold the bump itself)."""
    exc = config.excitation
    if exc.name == "bump" and exc.bump_start_s < config.metrics.skip_s:
        return 0.0
    return config.metrics.skip_s


def with_overrides(config: Config, overrides: Mapping[str, Any]) -> Config:
    """Return a copy of ``config`` with dotted-key values replaced and re-validated."""
    raw = to_dict(config)
    for key, value in overrides.items():
        apply_override(raw, key.split("."), value)
    return build_section(Config, raw, "")


def to_dict(obj: Any) -> dict[str, Any]:
    """The config as plain nested dicts (for recordings, JSON and YAML output)."""
    return dataclasses.asdict(obj)


def flatten(obj: Any, prefix: str = "") -> dict[str, Any]:
    """The config as ``{dotted.key: value}``."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            out.update(flatten(value, key + "."))
        else:
            out[key] = value
    return out
