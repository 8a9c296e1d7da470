"""Filling a frozen dataclass from a mapping, strictly: every key known, every value of its field's type and
within its field's checks.

    @dataclass(frozen=True)
    class LiquidConfig:
        particle_count: Annotated[int, Positive]
        particle_radius: Annotated[float, Positive]            # m
        ride_into_tilt: Annotated[float, Degrees, Between(0, 90, high_open=True)]   # held in rad

    liquid = from_mapping(LiquidConfig, raw["liquid"], "liquid")

Supported field types: bool, int, float (finite; an int is taken as a float), str, enum.Enum subclasses,
typing.Literal, X | None, tuple[X, ...] and tuple[X, Y, ...] of fixed length, nested frozen dataclasses (from a
mapping), and Mapping[str, Any] (a mapping handed over as written, for sections another reader checks).
A field with a default may be left out; every other field must be written.
"""

from __future__ import annotations

import dataclasses
import difflib
import enum
import functools
import math
import types
import typing
from dataclasses import dataclass
from typing import Annotated, Any, Mapping, TypeVar

from strict_config.errors import ConfigError, shown

T = TypeVar("T")


@dataclass(frozen=True)
class Between:
    """A number (or every number of a tuple) within [low, high]; `low_open` / `high_open` exclude the end."""

    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False

    def check(self, value: float) -> bool:
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return above and below

    def describe(self) -> str:
        if self == Positive:
            return "a positive number"
        if self == NonNegative:
            return "a number >= 0"
        lo = "(" if self.low_open else "["
        hi = ")" if self.high_open else "]"
        return f"a number in {lo}{self.low:g}, {self.high:g}{hi}"


Positive = Between(0.0, low_open=True)
NonNegative = Between(0.0)


class _Marker(enum.Enum):
    DEGREES = "degrees"  # written in degrees, held in radians
    ORDERED = "ordered"  # a [low, high] pair with low <= high (pairs of tuples: element by element)
    SIGNED = "signed"  # any sign: exempt from the section's default check (a coordinate, a joint angle)


Degrees = _Marker.DEGREES
Ordered = _Marker.ORDERED
Signed = _Marker.SIGNED


class _RangeMarker:
    """A number (a range of one value) or a [low, high] pair with low <= high; held as (low, high)."""


RANGE = _RangeMarker()
Range = Annotated[tuple[float, float], RANGE]


def _fail(key: str, problem: str, fix: str) -> typing.NoReturn:
    raise ConfigError(key, problem, fix)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _split_annotated(kind: Any) -> tuple[Any, tuple[Any, ...]]:
    if typing.get_origin(kind) is Annotated:
        base, *extras = typing.get_args(kind)
        return base, tuple(extras)
    return kind, ()


def _numbers_in(value: Any):
    if _is_number(value):
        yield value
    elif isinstance(value, tuple):
        for v in value:
            yield from _numbers_in(v)


def _to_radians(value: Any) -> Any:
    if isinstance(value, tuple):
        return tuple(_to_radians(v) for v in value)
    return math.radians(value) if _is_number(value) else value


def _convert(value: Any, kind: Any, key: str, default: Between | None = None,
             provided: Mapping[str, tuple[Any, str]] | None = None) -> Any:
    base, extras = _split_annotated(kind)
    if RANGE in extras and _is_number(value):
        value = [value, value]
    if Signed in extras:
        default = None  # nor for the values inside it
    out = _convert_base(value, base, key, default, provided)
    if default is not None and not any(isinstance(e, Between) for e in extras):
        extras = (*extras, default)
    for extra in extras:
        if isinstance(extra, Between):
            for number in _numbers_in(out):
                if not extra.check(number):
                    unit = " (degrees)" if Degrees in extras else ""
                    _fail(key, f"is {shown(number)}", f"write {extra.describe()}{unit}")
        elif extra is Ordered or extra is RANGE:
            if len(out) == 2 and all(isinstance(v, tuple) for v in out) and any(
                    lo > hi for lo, hi in zip(*out)):
                _fail(key, f"is {shown([list(v) for v in out])}, whose first corner is above its second",
                      "write [low corner, high corner]")
            if len(out) == 2 and not isinstance(out[0], tuple) and out[0] > out[1]:
                _fail(key, f"is the range {list(out)}, whose low end is above its high end",
                      f"write [low, high], e.g. {[out[1], out[0]]}")
    if Degrees in extras:
        out = _to_radians(out)
    return out


_TYPE_WORDS = {bool: "true or false", int: "a whole number", float: "a number", str: "a word (a name)"}


def _convert_base(value: Any, kind: Any, key: str, default: Between | None,
                  provided: Mapping[str, tuple[Any, str]] | None = None) -> Any:
    origin, args = typing.get_origin(kind), typing.get_args(kind)
    if kind is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        options = [a for a in args if a is not type(None)]
        if value is None and len(options) < len(args):
            return None
        if len(options) == 1:
            try:
                return _convert(value, options[0], key, default)
            except ConfigError as err:
                raise ConfigError(err.key, err.problem, err.fix + ", or null") from None
        _fail(key, "has a type this reader does not support", "report it")
    if origin is typing.Literal:
        if value in args and not isinstance(value, bool):
            return value
        _fail(key, f"is {shown(value)}", f"choose one of {list(args)}")
    if isinstance(kind, type) and issubclass(kind, enum.Enum):
        try:
            return kind(value)
        except ValueError:
            _fail(key, f"is {shown(value)}", f"choose one of {[m.value for m in kind]}")
    if isinstance(kind, type) and dataclasses.is_dataclass(kind):
        return from_mapping(kind, value, key, provided, numbers=default)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            _fail(key, f"is {shown(value)}, not a list", "write a list in [ ]")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{key}[{i}]", default) for i, v in enumerate(value))
        if len(value) != len(args):
            _fail(key, f"has {len(value)} values ({shown(list(value))})", f"write {len(args)} values")
        return tuple(_convert(v, a, f"{key}[{i}]", default) for i, (v, a) in enumerate(zip(value, args)))
    if origin in (Mapping, dict) or kind in (Mapping, dict) or origin is typing.Mapping:
        if not isinstance(value, Mapping):
            _fail(key, f"is {shown(value)}, not a mapping", "write its keys indented below it")
        return value
    if kind is bool:
        if isinstance(value, bool):
            return value
    elif kind is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif kind is float:
        if _is_number(value):
            if not math.isfinite(value):
                _fail(key, f"is {shown(value)}", "write a finite number")
            return float(value)
    elif kind is str:
        if isinstance(value, str):
            return value
    else:
        _fail(key, f"has the type {kind!r}, which this reader does not support", "report it")
    word = _TYPE_WORDS[kind]
    _fail(key, f"is {shown(value)}, not {word}", f"write {word}")


@functools.lru_cache(maxsize=None)
def _schema(cls: type) -> tuple[dict[str, Any], tuple[dataclasses.Field, ...]]:
    """A dataclass's resolved field types and its init fields (resolving the annotations is the slow part)."""
    return typing.get_type_hints(cls, include_extras=True), tuple(f for f in dataclasses.fields(cls) if f.init)


def from_mapping(cls: type[T], raw: Any, key: str, provided: Mapping[str, tuple[Any, str]] | None = None,
                 numbers: Between | None = None) -> T:
    """An instance of the frozen dataclass `cls` from the mapping `raw`, found at the key path `key`.

    `provided` holds fields that another section owns: name (dotted for a field of a nested dataclass, e.g.
    ``grasp.top_margin``) -> (value, the key path it is read from), the value taken as it is; writing one of them
    in `raw` is an error naming where it lives. `numbers` is the check of every number without a `Between` or
    `Signed` marker of its own (a section of sizes, times and speeds). Raises `ConfigError` (without the file:
    the caller adds it).
    """
    own: dict[str, tuple[Any, str]] = {}
    nested: dict[str, dict[str, tuple[Any, str]]] = {}
    for name, value in (provided or {}).items():
        head, dot, rest = name.partition(".")
        if dot:
            nested.setdefault(head, {})[rest] = value
        else:
            own[name] = value
    if raw is None:
        raw = {}
    if not isinstance(raw, Mapping):
        _fail(key, f"is {shown(raw)}, not a mapping of its keys", "write its keys indented below it")
    hints, fields = _schema(cls)
    names = [f.name for f in fields]
    for name in raw:
        where = f"{key}.{name}" if key else str(name)
        if name in own:
            _fail(where, "is set elsewhere", f"remove it here: it is read from {own[name][1]}")
        if name not in names:
            close = difflib.get_close_matches(str(name), names, n=1)
            fix = f"did you mean '{close[0]}'?" if close else f"the keys of {key or 'the file'} are {', '.join(names)}"
            _fail(where, "is not a known key", fix)
    missing = [f.name for f in fields if f.name not in own and f.name not in raw
               and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    if missing:
        where = ".".join(p for p in (key, missing[0]) if p)
        _fail(where if len(missing) == 1 else key, "is missing" if len(missing) == 1 else
              f"misses {', '.join(missing)}", "add it (the shipped scenes/kitchen_pour.yaml has every key)"
              if len(missing) == 1 else "add them (the shipped scenes/kitchen_pour.yaml has every key)")
    values: dict[str, Any] = {}
    for f in fields:
        where = f"{key}.{f.name}" if key else f.name
        if f.name in own:
            values[f.name] = own[f.name][0]
        elif f.name in raw:
            values[f.name] = _convert(raw[f.name], hints[f.name], where, numbers, nested.get(f.name))
    try:
        return cls(**values)
    except ConfigError as err:  # a dataclass's own __post_init__ check
        raise ConfigError(f"{key}.{err.key}" if err.key else key, err.problem, err.fix) from None
    except ValueError as err:
        raise ConfigError(key, f"is not consistent ({err})", "fix the values it names") from None


def project(cls: type[T], source: Any) -> T:
    """An instance of the frozen dataclass `cls` whose every field is the attribute of the same name of `source`
    (one section read once, seen through the narrower view another layer needs)."""
    return cls(**{f.name: getattr(source, f.name) for f in dataclasses.fields(cls) if f.init})
