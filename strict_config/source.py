"""Where a configuration comes from: a YAML file and `--set key.path=value` overrides on top of it.

    source = ConfigSource.read("scenes/kitchen_pour.yaml", ["liquid.particle_count=20"])
    source.raw       # the effective mapping (the file with the overrides applied)
    source.sha256    # the effective configuration's identity: the same for the same keys and values
"""

from __future__ import annotations

import copy
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

import yaml

from strict_config.errors import ConfigError, shown

_Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def read_yaml(path: Path | str) -> dict[str, Any]:
    """The top-level mapping of a YAML file; a missing, unreadable, empty or malformed file is a `ConfigError`."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError("", "does not exist", "pass the path of a YAML file like scenes/kitchen_pour.yaml", path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError("", f"cannot be read ({err})", "check its permissions and encoding (UTF-8)", path) from None
    try:
        raw = yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        at = f"line {mark.line + 1}, column {mark.column + 1}" if mark is not None else "somewhere"
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise ConfigError("", f"is not valid YAML at {at} ({problem})",
                          "fix the indentation, quotes or brackets there", path) from None
    if raw is None:
        raise ConfigError("", "is empty", "write the scene's sections (copy scenes/kitchen_pour.yaml)", path)
    if not isinstance(raw, dict):
        raise ConfigError("", f"holds {shown(raw)}, not a mapping of sections",
                          "write the scene's sections (copy scenes/kitchen_pour.yaml)", path)
    return raw


def parse_override(text: str) -> tuple[tuple[str, ...], Any]:
    """`key.path=value` as (key path, value); the value is read as YAML (`0.01`, `[0, 2]`, `true`, `CG`)."""
    key, sep, value = text.partition("=")
    parts = tuple(key.strip().split("."))
    if not sep or not key.strip() or any(not p for p in parts):
        raise ConfigError("--set", f"{shown(text)} is not key.path=value",
                          "write e.g. --set liquid.particle_count=20")
    try:
        parsed = yaml.load(value, Loader=_Loader)
    except yaml.YAMLError:
        raise ConfigError("--set", f"the value of {key} ({shown(value)}) is not valid YAML",
                          "quote it or fix its brackets") from None
    return parts, parsed


def apply_overrides(raw: Mapping[str, Any], overrides: Iterable[str]) -> dict[str, Any]:
    """A copy of `raw` with every `key.path=value` set; the key path must name an existing key (a misspelt one
    is an error here, before the strict reader sees the value)."""
    out = copy.deepcopy(dict(raw))
    for text in overrides:
        parts, value = parse_override(text)
        node: Any = out
        for depth, part in enumerate(parts):
            where = ".".join(parts[: depth + 1])
            if not isinstance(node, dict):
                raise ConfigError(where, f"(--set {text}) is below {'.'.join(parts[:depth])}, which holds no keys",
                                  "set the value itself, not a key below it")
            if part not in node:
                import difflib

                close = difflib.get_close_matches(part, [str(k) for k in node], n=1)
                raise ConfigError(where, f"(--set {text}) is not a key of the file",
                                  f"did you mean '{close[0]}'?" if close else
                                  f"choose one of {', '.join(map(str, node))}")
            if depth == len(parts) - 1:
                node[part] = value
            else:
                node = node[part]
    return out


def canonical_sha256(raw: Any) -> str:
    """SHA-256 of a mapping's keys and values (not its layout or comments)."""
    return hashlib.sha256(json.dumps(raw, sort_keys=True, separators=(",", ":"), default=str).encode()).hexdigest()


@dataclass(frozen=True)
class ConfigSource:
    """A configuration file with `--set` overrides: its effective mapping and identity."""

    path: Path
    overrides: tuple[str, ...] = ()
    raw: Mapping[str, Any] = field(default_factory=dict, compare=False, repr=False)
    sha256: str = ""

    @staticmethod
    def read(path: Path | str, overrides: Iterable[str] = ()) -> "ConfigSource":
        path, overrides = Path(path), tuple(overrides)
        try:
            raw = apply_overrides(read_yaml(path), overrides)
        except ConfigError as err:
            raise err.in_file(path) from None
        return ConfigSource(path, overrides, raw, canonical_sha256(raw))

    def locate(self, err: ConfigError) -> ConfigError:
        """`err` naming this file, and the `--set` override that wrote its key when one did."""
        for text in self.overrides:
            key = text.partition("=")[0].strip()
            if err.key == key or err.key.startswith((f"{key}.", f"{key}[")):
                err = ConfigError(err.key, f"{err.problem} (from --set {text})", err.fix, err.source)
                break
        return err.in_file(self.path)

    def describe(self) -> str:
        """The file and its overrides, as a user would write them on the command line."""
        return " ".join([str(self.path), *(f"--set {o}" for o in self.overrides)])
