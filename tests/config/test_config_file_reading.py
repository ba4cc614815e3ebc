"""``--config`` files: duplicate keys, binary files, directories, FIFOs and huge files are
refused as config errors naming the key or the file."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from seatctl.config import load_config, read_yaml
from seatctl.errors import ConfigError
from seatctl.io.textfile import MAX_YAML_BYTES


def test_a_second_watchdog_block_does_not_replace_the_first(tmp_path: Path) -> None:
    path = tmp_path / "two-blocks.yaml"
    path.write_text(
        "watchdog:\n  i_max_a: 1.0\nplant:\n  mass_kg: 70\nwatchdog:\n  stale_ticks: 5\n"
    )
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert info.value.key == "watchdog"
    assert "duplicate key (lines 1 and 5)" in str(info.value)
    assert str(path) in str(info.value)


def test_a_key_twice_in_one_section_is_refused_with_its_dotted_path(tmp_path: Path) -> None:
    path = tmp_path / "twice.yaml"
    path.write_text("watchdog:\n  i_max_a: 1.0\n  stale_ticks: 5\n  i_max_a: 2.0\n")
    with pytest.raises(ConfigError, match=r"'watchdog\.i_max_a': duplicate key \(lines 2 and 4\)"):
        load_config(path)


def test_an_override_value_with_a_duplicate_key_is_refused() -> None:
    with pytest.raises(ConfigError, match="duplicate key"):
        load_config(None, ["backend.udp.bind={a: 1, a: 2}"])


def test_a_binary_config_is_refused_naming_the_file(tmp_path: Path) -> None:
    path = tmp_path / "image.yaml"
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)))
    with pytest.raises(ConfigError, match=r"'--config'.*image\.yaml.*not UTF-8 text"):
        load_config(path)


def test_a_directory_as_config_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="is a directory"):
        load_config(tmp_path)


def test_a_fifo_as_config_is_refused_without_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)  # nobody writes: reading it would wait forever
    with pytest.raises(ConfigError, match=r"FIFO"):
        load_config(fifo)


def test_a_device_as_config_is_refused() -> None:
    with pytest.raises(ConfigError, match="is a device"):
        load_config("/dev/zero")


def test_a_file_larger_than_any_config_is_refused_unread(tmp_path: Path) -> None:
    path = tmp_path / "huge.yaml"
    with path.open("wb") as handle:
        handle.truncate(64 * MAX_YAML_BYTES)  # sparse: costs no disk
    with pytest.raises(
        ConfigError, match=rf"too large for a YAML config file \(at most {MAX_YAML_BYTES} bytes"
    ):
        load_config(path)


def test_params_files_are_named_by_their_option(tmp_path: Path) -> None:
    path = tmp_path / "list.yaml"
    path.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match=r"'--params'.*mapping at the top level"):
        read_yaml(path, "--params")


def test_shipped_configs_have_no_duplicate_keys() -> None:
    configs = Path(__file__).resolve().parents[2] / "configs"
    names = sorted(configs.glob("*.yaml"))
    assert names
    for path in names:
        read_yaml(path)
