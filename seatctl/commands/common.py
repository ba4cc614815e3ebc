"""Options and output helpers shared by the subcommands."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Mapping
from typing import Any

# Every command's config is finalised here for a run: the kernels must have added their
# step-stability check to the config engine before the first config is validated.
import seatctl.kernels  # noqa: F401
from seatctl.config import Config, load_config


def add_config_options(parser: argparse.ArgumentParser, *, json_flag: bool = True) -> None:
    """Add ``--config``, ``--set`` and (optionally) ``--json`` to a subcommand."""
    parser.add_argument(
        "--config",
        metavar="FILE",
        default=None,
        help="YAML config (default: the packaged configs/paper.yaml)",
    )
    parser.add_argument(
        "--set",
        metavar="KEY=VALUE",
        action="append",
        default=[],
        dest="overrides",
        help="override a config key (dotted path), may repeat",
    )
    if json_flag:
        parser.add_argument("--json", action="store_true", help="print the result as JSON")


def config_from_args(args: argparse.Namespace, extra: list[str] | None = None) -> Config:
    """Load the config named by ``--config`` with ``--set`` and command-specific overrides.

    ``extra`` overrides (from options such as ``--mass``) are applied after ``--set``.
    """
    overrides = list(getattr(args, "overrides", []) or []) + list(extra or [])
    return load_config(getattr(args, "config", None), overrides)


def _jsonable(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if hasattr(value, "item") and callable(value.item):  # numpy scalar
        return _jsonable(value.item())
    return value


def print_json(payload: Mapping[str, Any]) -> None:
    """Print ``payload`` as one JSON object (NaN and inf become null)."""
    json.dump(_jsonable(payload), sys.stdout, indent=2, sort_keys=False)
    sys.stdout.write("\n")


def print_table(rows: Mapping[str, Any], title: str | None = None) -> None:
    """Print ``key value`` lines aligned, numbers with 4 significant digits."""
    if title:
        print(title)
    width = max((len(k) for k in rows), default=0)
    for key, value in rows.items():
        text = f"{value:.4g}" if isinstance(value, float) else str(value)
        print(f"  {key:<{width}}  {text}")
