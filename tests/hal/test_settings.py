"""The settings contract: sections built from mappings, refused with the key and the range."""

from __future__ import annotations

import pickle

import pytest

from hal import HalConfigurationError, HostLimits, SettingsError, setting, settings_section
from hal.settings import check_host, from_mapping
from seatctl.config import load_config


@settings_section
class Inner:
    depth_m: float = setting(0.1, lo=0.0, lo_open=True, hi=1.0, doc="how deep")


@settings_section
class Demo:
    gain: float = setting(1.0, lo=0.0, hi=10.0)
    mode: str = setting("a", choices=("a", "b"))
    count: int = setting(3, lo=1)
    inner: Inner = setting(Inner())

    def check_host(self, prefix: str, limits: HostLimits) -> None:
        if self.gain > limits.i_max_a:
            raise SettingsError(f"{prefix}.gain", "above the current limit", f"<= {limits.i_max_a}")


def test_missing_keys_take_their_defaults_and_ints_become_floats() -> None:
    built = from_mapping(Demo, {"gain": 2, "inner": {"depth_m": 0.5}}, "backend.demo")
    assert built == Demo(gain=2.0, mode="a", count=3, inner=Inner(depth_m=0.5))
    assert isinstance(built.gain, float)


@pytest.mark.parametrize(
    ("raw", "key", "allowed"),
    [
        ({"gain": 11.0}, "backend.demo.gain", "0.0 to 10.0"),
        ({"gain": "x"}, "backend.demo.gain", "0.0 to 10.0"),
        ({"mode": "c"}, "backend.demo.mode", "a, b"),
        ({"count": 1.5}, "backend.demo.count", ">= 1"),
        ({"inner": {"depth_m": 0.0}}, "backend.demo.inner.depth_m", "0.0 (exclusive) to 1.0"),
        ({"volume": 1}, "backend.demo.volume", "count, gain, inner, mode"),
    ],
)
def test_a_bad_value_names_the_key_and_what_is_allowed(raw: dict, key: str, allowed: str) -> None:
    with pytest.raises(SettingsError) as err:
        from_mapping(Demo, raw, "backend.demo")
    assert err.value.key == key and err.value.allowed == allowed
    assert isinstance(err.value, HalConfigurationError)
    assert f"config key '{key}'" in str(err.value)


def test_a_section_checks_itself_against_the_host() -> None:
    demo = from_mapping(Demo, {"gain": 3.0}, "backend.demo")
    check_host(demo, "backend.demo", HostLimits(period_s=0.001, i_max_a=5.0))
    with pytest.raises(SettingsError, match=r"backend\.demo\.gain.*above the current limit"):
        check_host(demo, "backend.demo", HostLimits(period_s=0.001, i_max_a=2.0))


def test_the_composed_backend_section_survives_pickling() -> None:
    # Studies send configs to worker processes: the section class is built at run time.
    config = load_config(None, ["backend.udp.peer=10.0.0.2:25000"])
    again = pickle.loads(pickle.dumps(config))
    assert again == config and again.backend.udp.peer == "10.0.0.2:25000"
