"""Every current the daemon writes to the driver is finite and in [0, I_max] (docs/design.md 8).

Two ways in from outside the kernels, each through the real loop, the real
``control_tick`` and the real sim amplifier port (whose ``write`` is wrapped to keep
every value):

- the controller's output forced to anything: the passive law outputs its parameter
  ``passive_current_a``, so the daemon's controller parameters are replaced (bypassing
  config validation) before each tick with a value hypothesis chose;
- the sensors forced to anything: the sample stream is replaced by arbitrary values
  (NaN, +-inf, 1e308), which the backstepping laws turn into arbitrary commands.

And the limit itself: a config asking more than 2.0 A is refused, naming the key.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drivers.sim import SimBackend, SimSensorPort
from hal import Sample
from seatctl.cli import main
from seatctl.config import I_MAX_HARD_LIMIT_A, Config, load_config
from seatctl.errors import ConfigError
from seatctl.kernels.watchdog import trip_counts
from seatctl.runtime.backends import context_for
from seatctl.runtime.clock import VirtualClock
from seatctl.runtime.loop import ControlDaemon, StopFlag

ANY_FLOAT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 2.0, 2.0000001, -1.0]),
    st.floats(min_value=-0.5, max_value=3.0),
)

_CONFIGS: dict[tuple[str, float], Config] = {}


def _config(controller: str, i_max_a: float) -> Config:
    key = (controller, i_max_a)
    if key not in _CONFIGS:
        _CONFIGS[key] = load_config(
            None,
            [
                f"controller.name={controller}",
                "excitation.name=em3",
                "excitation.duration_s=2",
                f"watchdog.i_max_a={i_max_a}",
                "runtime.clock=virtual",
                "runtime.freeze_gc=false",
            ],
        )
    return _CONFIGS[key]


def _capture(backend: SimBackend) -> list[float]:
    written: list[float] = []
    port = backend.current
    original = port.write

    def write(current_a: float) -> None:
        written.append(current_a)
        original(current_a)

    port.write = write  # type: ignore[method-assign]
    return written


def _assert_bounded(written: list[float], i_max_a: float) -> None:
    assert written, "nothing was written"
    for value in written:
        assert math.isfinite(value), value
        assert 0.0 <= value <= i_max_a <= I_MAX_HARD_LIMIT_A, value


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    outputs=st.lists(ANY_FLOAT, min_size=1, max_size=120),
    i_max_a=st.sampled_from([2.0, 1.5, 0.25]),
)
def test_daemon_writes_bounded_current_for_any_controller_output(
    outputs: list[float], i_max_a: float
) -> None:
    config = _config("passive", i_max_a)
    backend = SimBackend.from_context(context_for(SimBackend, config))
    written = _capture(backend)
    daemon = ControlDaemon(config, backend, clock=VirtualClock())
    stop = StopFlag()
    try:
        daemon.activate()
        for value in outputs:
            # The loop binds the parameters at its start; one tick per run() call lets
            # each tick see its own forced output.
            daemon.controller.params = daemon.controller.params._replace(passive_current_a=value)
            daemon.run(1, stop)
    finally:
        daemon.deactivate()
        daemon.close()
    _assert_bounded(written, i_max_a)
    assert backend.current.enabled is False


class ArbitrarySensors(SimSensorPort):
    """Hands out the given samples, one per tick, then nothing."""

    def __init__(self, backend: SimBackend, values: list[tuple[float, float, float]]) -> None:
        super().__init__(backend.seat)
        self.values = values
        self.calibrating = True
        self.k = 0

    def read(self, timeout_s: float) -> Sample | None:
        sample = super().read(timeout_s)
        if sample is None or self.calibrating or self.k >= len(self.values):
            return sample
        acc_seat, acc_base, rel_disp = self.values[self.k]
        self.k += 1
        return Sample(
            seq=sample.seq, t=sample.t, acc_seat=acc_seat, acc_base=acc_base, rel_disp=rel_disp
        )


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    values=st.lists(st.tuples(ANY_FLOAT, ANY_FLOAT, ANY_FLOAT), min_size=1, max_size=100),
    controller=st.sampled_from(["skyhook", "abc", "abcc"]),
)
def test_daemon_writes_bounded_current_for_any_sensor_values(
    values: list[tuple[float, float, float]], controller: str
) -> None:
    config = _config(controller, 2.0)
    backend = SimBackend.from_context(context_for(SimBackend, config))
    sensors = ArbitrarySensors(backend, values)
    backend._sensors = sensors
    written = _capture(backend)
    daemon = ControlDaemon(config, backend, clock=VirtualClock())
    try:
        daemon.activate()
        sensors.calibrating = False
        daemon.run(len(values) + 10, StopFlag())
    finally:
        daemon.deactivate()
        daemon.close()
    _assert_bounded(written, 2.0)


@pytest.mark.parametrize("asked", ["2.0000001", "2.5", "100", "1e9"])
def test_config_asking_more_than_two_amps_is_refused(asked: str) -> None:
    with pytest.raises(ConfigError) as err:
        load_config(None, [f"watchdog.i_max_a={asked}"])
    assert err.value.key == "watchdog.i_max_a"
    assert "2.0" in str(err.value)


def test_config_file_asking_more_than_two_amps_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "hot.yaml"
    path.write_text("watchdog:\n  i_max_a: 3.0\n")
    code = main(["run", "--backend", "sim", "--duration", "1", "--config", str(path)])
    err = capsys.readouterr().err
    assert code == 2
    assert "watchdog.i_max_a" in err
    assert "0.0 to 2.0" in err


def test_forced_outputs_reach_the_driver_clamped() -> None:
    # The forcing above is real: these outputs arrive at the port as the law says.
    config = _config("passive", 1.5)
    backend = SimBackend.from_context(context_for(SimBackend, config))
    written = _capture(backend)
    daemon = ControlDaemon(config, backend, clock=VirtualClock())
    daemon.activate()
    start = len(written)
    try:
        for value in (1.0, 5.0, -3.0, 1e308, math.inf, 0.5):
            daemon.controller.params = daemon.controller.params._replace(passive_current_a=value)
            daemon.run(1, StopFlag())
    finally:
        daemon.deactivate()
        daemon.close()
    # inf is non-finite: it trips the watchdog, which then holds 0 A until re-armed.
    assert written[start:] == [1.0, 1.5, 0.0, 1.5, 0.0, 0.0]
    assert trip_counts(daemon.wd_state)["nonfinite"] == 1
