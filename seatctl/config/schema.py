"""Typed, validated configuration built once from YAML plus ``--set`` overrides.

Every section is a frozen dataclass whose fields carry their allowed range or choices in
``metadata``; :func:`load_config` walks the YAML mapping against that schema, so an unknown
key, a wrong type or an out-of-range value is refused with a :class:`ConfigError` naming
the dotted key and what is allowed. Nothing downstream ever sees a raw dict.
"""

from __future__ import annotations

import dataclasses
import functools
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, TypeVar

import yaml

from hal import registry as backend_registry
from hal import settings as hal_settings
from hal.errors import HalConfigurationError
from hal.limits import I_MAX_HARD_LIMIT_A
from hal.settings import HostLimits, SettingsError

# One declaration for the application's keys and the backends' settings.
from hal.settings import setting as fld
from seatctl.config.checks import run_config_checks
from seatctl.config.controllers import CONTROLLERS
from seatctl.config.strict_yaml import DuplicateKeyError, MergeKeyError, parse_yaml
from seatctl.errors import ConfigError, InputFileError
from seatctl.io.textfile import MAX_YAML_BYTES, read_user_text

__all__ = ["I_MAX_HARD_LIMIT_A"]  # the hard ceiling of the damper current lives in hal

T = TypeVar("T")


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
    """MR damper hyperbolic-tangent model, axial (paper eq. 5-8; docs/design.md 4.3)."""

    # A damper dissipates: no coefficient is negative (identify damper fits them >= 0).
    # The upper bounds are 100 times a heavy-vehicle MR damper's; what the simulator
    # can integrate at its step is checked on the whole config (seatctl.kernels.stability).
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
    """The simulated seat: mass, actuator delay and lag, integration (docs/design.md 4.4)."""

    mass_kg: float = fld(60.0, lo=20.0, hi=250.0)
    delay_s: float = fld(0.040, lo=0.0, hi=0.5, doc="transport delay tau_p")
    current_lag_s: float = fld(0.010, lo=0.0, hi=0.5, doc="coil time constant tau_mr; 0 = off")
    substeps: int = fld(4, lo=1, hi=256, doc="RK4 sub-steps per control tick")
    geometry: GeometryConfig = fld(GeometryConfig())
    spring: SpringConfig = fld(SpringConfig())
    damper: DamperConfig = fld(DamperConfig())


@section
class SensorsConfig:
    """Simulated sensor model: seeded white noise, bias and quantisation (docs/design.md 4.5)."""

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
    """State estimator from the three channels (docs/design.md 4.6)."""

    hp_corner_hz: float = fld(
        0.1, lo=0.0, lo_open=True, hi=2.0, doc="corner of the DC-blocking integrators"
    )
    rel_crossover_hz: float = fld(
        4.0, lo=0.0, lo_open=True, hi=100.0, doc="rel. velocity complementary crossover"
    )
    offset_window_s: float = fld(0.25, lo=0.0, hi=10.0, doc="seat at rest, offsets measured")


@section
class ControllerConfig:
    """Controller choice and gains (paper 3.1-3.3; docs/design.md 5)."""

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
    # Below 0.01 Hz the high-pass would take longer to settle than any run (and at a
    # denormal corner its settle time is not even a number).
    mass_band_low_hz: float = fld(
        0.5, lo=0.01, hi=10.0, doc="mass identification band-pass, lower corner"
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
    mpc_growing_blocks: bool = fld(
        True, doc="mpc: block j of a plan lasts j + 1 blocks (10, 20, 30 ms); false: one each"
    )
    mpc_horizon_s: float = fld(
        0.70, lo=0.01, hi=2.0, doc="mpc: how far the score looks past the plan reaching the coil"
    )
    mpc_tail_step_s: float = fld(
        0.010, lo=0.001, hi=0.05, doc="mpc: integration step over the held tail of the horizon"
    )
    mpc_steps_per_tick: int = fld(
        0,
        lo=0,
        hi=1000000,
        doc="mpc: model steps its search may take per tick; 0 = enough for the whole walk",
    )
    mpc_ar_order: int = fld(24, lo=1, hi=64, doc="mpc: order of the road's AR model")
    mpc_ar_window_s: float = fld(20.0, lo=0.5, hi=120.0, doc="mpc: AR least-squares window")
    mpc_ar_refit_s: float = fld(0.5, lo=0.01, hi=60.0, doc="mpc: AR refit period")
    mpc_gate_horizon_s: float = fld(
        0.10, lo=0.0, lo_open=True, hi=2.0, doc="mpc: how far ahead the AR model scores itself"
    )
    mpc_gate_window_s: float = fld(4.0, lo=0.1, hi=600.0, doc="mpc: averaging time of that score")
    mpc_gate_ratio: float = fld(
        0.35,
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
    """Base excitation (docs/design.md 6); ``name`` may also be ``file:PATH``."""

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
    """Evaluation window and metric options (docs/design.md 7)."""

    skip_s: float = fld(2.0, lo=0.0, hi=86400.0, doc="start-up transient left out of every metric")
    mtvv_window_s: float = fld(1.0, lo=0.0, lo_open=True, hi=3600.0)


@section
class WatchdogConfig:
    """Between controller and amplifier, in every mode (docs/design.md 8)."""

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
    """Scheduler and process settings (docs/design.md 8)."""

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
    """HDF5 recorder (docs/design.md 8)."""

    flush_interval_s: float = fld(0.5, lo=0.01, hi=1.0)


@section
class BackendConfig:
    """Which HAL backend the daemon uses, and the settings sections of every backend.

    The sections (``backend.udp``, ``backend.can``, ``backend.serial``,
    ``backend.amplifier``, and a plugin's own) are declared by the drivers
    (:attr:`hal.Backend.settings`) and composed here through the registry:
    :func:`backend_config_class` is this class with one field per section.
    """

    name: str = fld("sim", doc="a registered backend (see `seatctl run --backend help`)")

    def __getattr__(self, name: str) -> Any:
        # Only reached for a name that is no field: a section no backend declares.
        raise AttributeError(f"backend has no settings section '{name}'")

    def __reduce__(self) -> tuple[Any, tuple[dict[str, Any]]]:
        # The composed class is built at run time: pickle the values, rebuild the class.
        return _backend_config_from_values, (
            {f.name: getattr(self, f.name) for f in dataclasses.fields(typing.cast(Any, self))},
        )


@functools.cache
def backend_config_class() -> type[BackendConfig]:
    """:class:`BackendConfig` with one field per settings section of every backend the
    registry knows (built-ins and ``seatctl.backends`` entry points), in name order.

    Raises
    ------
    ConfigError
        Keyed ``backend`` when two backends declare one section name differently.
    """
    try:
        sections = backend_registry.all_settings(reserved=("name",))
    except HalConfigurationError as exc:
        raise ConfigError("backend", str(exc)) from exc
    fields = [
        (name, cls, field(default_factory=cls, metadata={"doc": cls.__doc__ or ""}))
        for name, cls in sorted(sections.items())
    ]
    composed = dataclasses.make_dataclass(
        "BackendConfig", fields, bases=(BackendConfig,), frozen=True, slots=True
    )
    composed.__module__ = __name__
    return composed


def _backend_config_from_values(values: dict[str, Any]) -> BackendConfig:
    return backend_config_class()(**values)


def _default_backend() -> BackendConfig:
    return backend_config_class()()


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
    backend: BackendConfig = field(default_factory=_default_backend, metadata={"doc": ""})
    bound: BoundConfig = fld(BoundConfig())

    def validate(self, prefix: str) -> None:
        # Backend settings may only be safe together with the host's limits (the
        # amplifier's voltages against watchdog.i_max_a): each section checks itself.
        limits = HostLimits(period_s=self.runtime.period_s, i_max_a=self.watchdog.i_max_a)
        where = f"{prefix}.backend" if prefix else "backend"
        for f in dataclasses.fields(typing.cast(Any, self.backend)):
            try:
                hal_settings.check_host(getattr(self.backend, f.name), f"{where}.{f.name}", limits)
            except SettingsError as exc:
                raise ConfigError(exc.key, exc.problem, exc.allowed) from exc
        # Rates against time steps need keys of several sections and the kernels'
        # integrators: the kernels add that check (seatctl.config.checks).
        run_config_checks(self)


DEFAULT_CONFIG_NAME = "paper.yaml"


def _configs_dir() -> Path:
    # Installed, configs/ is the package seatctl.configs; run from a source checkout (the
    # checkout's folder first on sys.path) it is the configs/ folder beside seatctl/.
    try:
        return Path(str(resources.files("seatctl.configs")))
    except ModuleNotFoundError:
        return Path(__file__).resolve().parents[2] / "configs"


def default_config_path() -> Path:
    """Path of the packaged default config (``configs/paper.yaml``)."""
    return _configs_dir() / DEFAULT_CONFIG_NAME


def packaged_file(name: str) -> Path:
    """Path of a file shipped in ``configs/`` (a DBC file, an example config)."""
    return _configs_dir() / name


def _resolved_hints(cls: type) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    if cls is Config:
        hints["backend"] = backend_config_class()
    return hints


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
    # One schema engine for the application's sections and the backends' (hal.settings);
    # its errors become ConfigError (exit 2) here.
    try:
        return hal_settings.from_mapping(cls, raw, prefix, types=_resolved_hints(cls))
    except SettingsError as exc:
        raise ConfigError(exc.key, exc.problem, exc.allowed) from exc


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
        :data:`~seatctl.io.textfile.MAX_YAML_BYTES`, not valid YAML or not a mapping; keyed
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
