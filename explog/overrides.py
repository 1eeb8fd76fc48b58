"""The one override path: how a field is named and how text becomes its value.

``explog run``'s flags (``--planner.distance-weight-per-m 0.1``), a sweep's ``--grid``
(``planner.distance_weight_per_m=0.05,0.1``, or the flag's dashed spelling) and the short
aliases all name a :class:`explorer.config.RunConfig` field through :func:`field_name`; text
becomes the field's value through :func:`parse_value`, which uses tyro's own parser for the
field's type (so a flag and a grid value are read alike, ``Literal`` choices included); the
values then meet the configuration in :func:`explorer.config.with_values`, which also checks
the typed values of a TOML file or a log. A bad name or value is one :class:`InputError` line
(exit code 2 at the CLI), made here and never from tyro's rendered error text.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from explorer.config import choices_of, config_fields, unknown_field
from explorer.errors import InputError

ALIASES = {
    "--env": "--env-path",
    "--max-range-m": "--sensor.max-range-m",
    "--resolution-m": "--mapping.resolution-m",
    "--time-cap-s": "--planner.time-cap-s",
    "--weights": "--prediction.weights-path",
    "--device": "--prediction.device",
    "--log-scans": "--sensor.log-all-scans",
}
"""Today's short flags (README, Makefile, scripts) -> the generated dotted option."""


def flag_of(name: str) -> str:
    """The ``explog run`` option of a dotted field: ``planner.n_yaws`` -> ``--planner.n-yaws``."""
    return "--" + name.replace("_", "-")


@functools.cache
def _by_flag() -> dict[str, str]:
    return {flag_of(name): name for name in config_fields()}


@functools.cache
def _negations() -> dict[str, str]:
    """``--no-score-all`` -> ``score_all``, ``--planner.no-wide-search`` -> ``planner.wide_search``
    (tyro's spelling of a false boolean)."""
    out = {}
    for name, kind in config_fields().items():
        if kind is bool:
            head, dot, leaf = name.rpartition(".")
            out[flag_of(f"{head}{dot}no_{leaf}")] = name
    return out


def config_flags() -> list[str]:
    """Every option spelling of a configuration field (dotted, negated booleans, aliases),
    sorted: what shell completion offers for ``explog run`` and ``explog branch``."""
    return sorted({*_by_flag(), *_negations(), *ALIASES})


def field_name(spelling: str) -> str:
    """The dotted field a user's spelling names, or an InputError.

    Accepted: the dotted field name (``planner.distance_weight_per_m``), the option of
    ``explog run`` with or without its dashes in front (``--planner.distance-weight-per-m``,
    ``planner.distance-weight-per-m``) and the short aliases (``--max-range-m``, ``env``).
    """
    text = spelling.strip()
    if text in config_fields():
        return text
    flag = "--" + text.lstrip("-").replace("_", "-")
    flag = ALIASES.get(flag, flag)
    if flag in _by_flag():
        return _by_flag()[flag]
    raise unknown_field(text)


def _describe(kind: Any) -> str:
    allowed = choices_of(kind)
    if allowed is not None:
        return "one of " + ", ".join(map(str, allowed))
    return {int: "an integer", float: "a number", bool: "true or false"}.get(kind, "a string")


def parse_value(name: str, text: str, *, spelling: str | None = None) -> Any:
    """Text -> the value of the dotted field ``name``, parsed as tyro parses its option.

    Booleans also read as ``true``/``false``/``1``/``0`` (a grid value; the flag itself is
    ``--x``/``--no-x``). A value the type refuses is an InputError naming ``spelling`` (the
    field as the user wrote it; default: the dotted name).
    """
    from tyro.constructors import ConstructorRegistry, PrimitiveTypeInfo

    kind = config_fields()[name]
    shown = spelling or name
    bad = InputError(f"{shown} takes {_describe(kind)}, got {text!r}")
    if kind is bool:
        lowered = text.strip().lower()
        if lowered not in ("true", "false", "1", "0"):
            raise bad
        return lowered in ("true", "1")
    spec = ConstructorRegistry.get_primitive_spec(PrimitiveTypeInfo.make(kind, set()))
    if isinstance(spec, Exception) or spec.nargs != 1:  # a field type tyro cannot take as text
        raise InputError(f"{shown} cannot be set from text")
    if spec.choices is not None and text not in spec.choices:
        raise bad
    try:
        return spec.instance_from_str([text])
    except ValueError:
        raise bad from None


def parse_values(pairs: Sequence[tuple[str, str]]) -> dict[str, Any]:
    """``[(spelling, text), ...]`` -> ``{dotted field: value}`` (see :func:`parse_value`)."""
    values: dict[str, Any] = {}
    for spelling, text in pairs:
        name = field_name(spelling)
        values[name] = parse_value(name, text, spelling=spelling)
    return values


@dataclass(frozen=True)
class SplitArgs:
    """argv split into the configuration's options and the rest."""

    values: dict[str, Any]
    """Dotted field -> value, from the configuration options (last one wins)."""
    rest: list[str]
    """Every other token, in order."""


def split_config_options(argv: Sequence[str]) -> SplitArgs:
    """Take the RunConfig options (``--x V``, ``--x=V``, ``--flag``/``--no-flag``) out of argv.

    Aliases are expanded; each value is parsed by :func:`parse_value`. Tokens that name no
    configuration field are left in ``rest`` for the caller's own options.
    """
    by_flag, negations = _by_flag(), _negations()
    fields = config_fields()
    values: dict[str, Any] = {}
    rest: list[str] = []
    k = 0
    while k < len(argv):
        token = argv[k]
        flag, eq, inline = token.partition("=")
        flag = ALIASES.get(flag, flag)
        if flag in negations and not eq:
            values[negations[flag]] = False
            k += 1
            continue
        name = by_flag.get(flag)
        if name is None:
            rest.append(token)
            k += 1
            continue
        if fields[name] is bool:
            if eq:
                raise InputError(f"{flag} takes no value (use {flag} or its --no- form)")
            values[name] = True
            k += 1
            continue
        if eq:
            text = inline
            k += 1
        elif k + 1 < len(argv):
            text = argv[k + 1]
            k += 2
        else:
            raise InputError(f"{flag} needs a value ({_describe(fields[name])})")
        values[name] = parse_value(name, text, spelling=flag)
    return SplitArgs(values, rest)
