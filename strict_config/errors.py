"""The configuration error: one line naming the file, the key path, the problem and the fix."""

from __future__ import annotations

from pathlib import Path


def shown(value: object, limit: int = 60) -> str:
    """A value as an error line shows it: its repr, on one line, cut at `limit` characters."""
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


class ConfigError(ValueError):
    """A configuration value (or its absence) that cannot be used.

    `key` is the dotted key path (``liquid.particle_radius``, ``objects.cup.families.mug.height``), `problem` what
    is wrong and `fix` what to write instead; `source` the file, once known (`in_file` adds it).
    """

    def __init__(self, key: str, problem: str, fix: str, source: Path | str | None = None):
        self.key, self.problem, self.fix, self.source = key, problem, fix, source
        super().__init__(self._line())

    def _line(self) -> str:
        where = f"{self.source}: " if self.source is not None else ""
        key = f"{self.key} " if self.key else ""
        return " ".join(f"{where}{key}{self.problem}; {self.fix}".split())

    def in_file(self, source: Path | str) -> "ConfigError":
        """The same error, naming `source` (kept when it already names a file)."""
        if self.source is not None:
            return self
        return type(self)(self.key, self.problem, self.fix, source)

    def __reduce__(self):  # picklable across worker processes despite the keyword constructor
        return (type(self), (self.key, self.problem, self.fix, self.source))
