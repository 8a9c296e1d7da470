"""Reading tuning sections of the scene YAML (the controller's `sequencer:`, `skills:` and `ik:`; pour reads the
`geometry:` section with it too) into frozen parameter dataclasses: every field once, numbers, lists of numbers
or a nested mapping for a field that is itself a parameter dataclass, nothing unknown."""

from __future__ import annotations

import typing
from dataclasses import fields, is_dataclass
from typing import Any, Mapping, TypeVar

T = TypeVar("T")


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{where} must be a number, got {value!r}")
    return float(value)


def _convert(value: Any, kind: Any, where: str) -> Any:
    """`value` as the field type `kind`: bool, int, float, a tuple of floats (or of tuples of floats), or a parameter
    dataclass (from a mapping)."""
    if isinstance(kind, type) and is_dataclass(kind):
        return params_from_mapping(kind, value, where)
    if typing.get_origin(kind) is tuple:
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"{where} must be a list, got {value!r}")
        inner = typing.get_args(kind)[0]
        return tuple(_convert(v, inner, f"{where}[{i}]") for i, v in enumerate(value))
    if kind is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{where} must be true or false, got {value!r}")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{where} must be a whole number, got {value!r}")
        return value
    return _number(value, where)


def params_from_mapping(cls: type[T], raw: Mapping[str, Any], section: str) -> T:
    """An instance of the parameter dataclass `cls` from the YAML section `section`; raises ValueError naming the
    missing or unknown keys, or the value of the wrong kind."""
    if not isinstance(raw, Mapping):
        raise ValueError(f"{section}: must be a mapping of its parameters, got {raw!r}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in fields(cls)]
    missing, unknown = sorted(set(names) - set(raw)), sorted(set(raw) - set(names))
    if missing or unknown:
        raise ValueError(f"{section}: " + "; ".join(
            ([f"missing {', '.join(missing)}"] if missing else [])
            + ([f"unknown {', '.join(unknown)} (the keys are {', '.join(names)})"] if unknown else [])))
    return cls(**{name: _convert(raw[name], hints[name], f"{section}.{name}") for name in names})
