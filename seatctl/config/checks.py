"""Checks of a whole configuration that the layers above the config engine contribute.

The schema checks each key against its own range; some limits only exist for the code
that will run the config (the kernels' integrators diverge when a rate times their step is
too large). That code knows the limit, so it adds its check here, and the engine runs every
added check whenever it validates a :class:`~seatctl.config.Config`, without importing
anything above itself.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from seatctl.config.schema import Config

#: A whole-config check: returns nothing, raises ConfigError naming the key to change.
ConfigCheck = Callable[["Config"], None]

_CHECKS: list[ConfigCheck] = []


def add_config_check(check: ConfigCheck) -> None:
    """Run ``check`` on every configuration validated from now on (once, however often added).

    Parameters
    ----------
    check
        Called with the built config; raises :class:`~seatctl.errors.ConfigError` to
        refuse it.
    """
    if check not in _CHECKS:
        _CHECKS.append(check)


def run_config_checks(config: Config) -> None:
    """Run every added check on ``config``, in the order they were added.

    Parameters
    ----------
    config
        The configuration being validated.

    Raises
    ------
    ConfigError
        From the first check that refuses it.
    """
    for check in _CHECKS:
        check(config)
