"""How a backend declares its settings: frozen sections of typed, bounded, documented keys.

A backend names its sections in :attr:`hal.Backend.settings` (``{"udp": UdpSettings}``);
the application places each under ``backend.<section>`` of its configuration, builds it
with :func:`from_mapping` and hands the built sections back in the
:class:`hal.BackendContext` when it opens the backend. A section is a class decorated
with :func:`settings_section` whose fields are declared with :func:`setting`::

    @settings_section
    class LoopbackSettings:
        gain: float = setting(1.0, lo=0.0, hi=10.0, doc="output per input")

Field types are ``bool``, ``int``, ``float``, ``str`` or a nested section. A section may
define ``validate(self, prefix)`` for checks across its own keys and
``check_host(self, prefix, limits)`` for checks against the host's
:class:`HostLimits`; both raise :class:`SettingsError`.
"""

from __future__ import annotations

import dataclasses
import math
import re
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

from hal.errors import HalConfigurationError

T = TypeVar("T")


class SettingsError(HalConfigurationError):
    """A setting has a bad value or does not exist.

    Parameters
    ----------
    key
        Dotted path of the offending key (``backend.udp.peer``).
    problem
        What is wrong with it.
    allowed
        What would have been accepted: a range, a type, or the valid names (listed sorted).
    """

    def __init__(self, key: str, problem: str, allowed: str | Iterable[str] | None = None) -> None:
        self.key = key
        self.problem = problem
        self.allowed: str | None = (
            allowed if allowed is None or isinstance(allowed, str) else ", ".join(sorted(allowed))
        )
        message = f"config key '{key}': {problem}"
        if self.allowed:
            message += f" (allowed: {self.allowed})"
        super().__init__(message)


@dataclass(frozen=True, slots=True)
class HostLimits:
    """What the host imposes on every backend, for the checks a section makes at load.

    Attributes
    ----------
    period_s
        Control period [s].
    i_max_a
        The watchdog's current limit [A], never above :data:`hal.I_MAX_HARD_LIMIT_A`.
    """

    period_s: float
    i_max_a: float


def setting(
    default: Any,
    *,
    lo: float | None = None,
    hi: float | None = None,
    choices: tuple[str, ...] | None = None,
    lo_open: bool = False,
    doc: str = "",
) -> Any:
    """Declare a setting with its default and its allowed range or choices.

    Parameters
    ----------
    default
        Value used when the configuration does not set the key.
    lo, hi
        Inclusive bounds for numbers (``lo_open`` makes the lower bound exclusive).
    choices
        Allowed strings.
    lo_open
        Make the lower bound exclusive (a rate or a time that must be above 0).
    doc
        One line saying what the key means, with its unit.

    Returns
    -------
    dataclasses.Field
        The field, its bounds in ``metadata``.
    """
    meta = {"lo": lo, "hi": hi, "choices": choices, "lo_open": lo_open, "doc": doc}
    if isinstance(default, (dict, list)) or dataclasses.is_dataclass(default):
        return field(default_factory=lambda: default, metadata=meta)
    return field(default=default, metadata=meta)


def settings_section(cls: type[T]) -> type[T]:
    """Make ``cls`` a frozen, slotted settings section."""
    return dataclass(frozen=True, slots=True)(cls)


def is_section(kind: Any) -> bool:
    """Whether ``kind`` is a section class (a dataclass type), not a value type."""
    return isinstance(kind, type) and dataclasses.is_dataclass(kind)


_FLOAT_TEXT = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+", re.ASCII)


def range_text(meta: Mapping[str, Any]) -> str:
    """The allowed range of a number setting, as an error message shows it."""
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


def coerce_value(key: str, value: Any, kind: Any, meta: Mapping[str, Any]) -> Any:
    """``value`` checked against the type ``kind`` and the bounds in ``meta``.

    Parameters
    ----------
    key
        Dotted key, for the message.
    value
        What the configuration holds (a YAML scalar).
    kind
        ``bool``, ``int``, ``float`` or ``str``.
    meta
        The field's metadata from :func:`setting`.

    Returns
    -------
    Any
        The value (an ``int`` given for a ``float`` becomes a ``float``).

    Raises
    ------
    SettingsError
        On a wrong type, a non-finite number, a value out of range or not among the choices.
    """
    if kind is bool:
        if not isinstance(value, bool):
            raise SettingsError(key, f"expected true or false, got {value!r}", "true, false")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise SettingsError(key, f"expected an integer, got {value!r}", range_text(meta))
        number: float = value
    elif kind is float:
        if isinstance(value, str) and _FLOAT_TEXT.fullmatch(value.strip()):
            value = float(value)  # YAML 1.1 reads 1e6 (no dot) as a string
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SettingsError(key, f"expected a number, got {value!r}", range_text(meta))
        number = float(value)
        if not math.isfinite(number):
            raise SettingsError(key, f"expected a finite number, got {value!r}", range_text(meta))
        value = number
    elif kind is str:
        if not isinstance(value, str):
            raise SettingsError(key, f"expected a string, got {value!r}", _choices_text(meta))
        choices = meta.get("choices")
        if choices and value not in choices:
            raise SettingsError(key, f"unknown value '{value}'", choices)
        return value
    else:  # pragma: no cover - schema error, not user error
        raise TypeError(f"unsupported setting type {kind!r} for {key}")
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None and (number < lo or (meta.get("lo_open") and number == lo)):
        raise SettingsError(key, f"{value} is out of range", range_text(meta))
    if hi is not None and number > hi:
        raise SettingsError(key, f"{value} is out of range", range_text(meta))
    return value


def field_types(cls: type) -> dict[str, Any]:
    """The resolved type of each field of the section ``cls``."""
    return typing.get_type_hints(cls)


def from_mapping(
    cls: type[T], raw: Any, prefix: str = "", types: Mapping[str, Any] | None = None
) -> T:
    """Build the section ``cls`` from the mapping ``raw``, validating every key.

    Parameters
    ----------
    cls
        A section class (:func:`settings_section`).
    raw
        Its mapping (``None`` for all defaults); keys it lacks take their defaults.
    prefix
        Dotted path of the section, for messages (``backend.loopback``).
    types
        The field types to use instead of ``cls``'s annotations (a caller that composes
        a section at run time passes them).

    Returns
    -------
    T
        The built section; its ``validate(prefix)``, if any, has passed.

    Raises
    ------
    SettingsError
        On an unknown key, a wrong type or a value out of range.
    """
    if raw is None:
        raw = {}
    if not isinstance(raw, Mapping):
        raise SettingsError(
            prefix or "<top level>", f"expected a mapping, got {raw!r}", "a mapping of keys"
        )
    hints = dict(types) if types is not None else field_types(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    for key in raw:
        if key not in fields:
            where = f"{prefix}.{key}" if prefix else str(key)
            raise SettingsError(where, "unknown key", fields)
    values: dict[str, Any] = {}
    for name, f in fields.items():
        key = f"{prefix}.{name}" if prefix else name
        kind = hints[name]
        if is_section(kind):
            values[name] = from_mapping(kind, raw.get(name), key)
        elif name in raw:
            values[name] = coerce_value(key, raw[name], kind, f.metadata)
    obj = cls(**values)
    validate = getattr(obj, "validate", None)
    if validate is not None:
        validate(prefix)
    return obj


def check_host(section: Any, prefix: str, limits: HostLimits) -> None:
    """Run ``section.check_host(prefix, limits)`` where the section defines it.

    Raises
    ------
    SettingsError
        From the section.
    """
    check = getattr(section, "check_host", None)
    if check is not None:
        check(prefix, limits)


#: The settings of a backend that reads none.
NO_SETTINGS: Mapping[str, type] = {}
