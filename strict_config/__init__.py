"""One strict reader for configuration files: frozen dataclasses filled from YAML mappings.

Every package may import it (it imports no other first-party package). A field's type says what a value may be
(a number, a whole number, a flag, a word, a choice, a tuple, a nested dataclass); `typing.Annotated` markers add
the checks a type cannot say (`Positive`, `NonNegative`, `Between`, `Ordered`) and the one unit conversion
(`Degrees`: written in degrees, held in radians). Unknown, misspelt and missing keys are errors. Every error is a
`ConfigError`: one line naming the file, the key path and the fix.
"""

from strict_config.cli import add_config_arguments
from strict_config.errors import ConfigError
from strict_config.loader import (
    Between,
    Degrees,
    NonNegative,
    Ordered,
    Positive,
    Range,
    Signed,
    from_mapping,
    project,
)
from strict_config.source import ConfigSource, apply_overrides, parse_override, read_yaml

__all__ = [
    "Between",
    "ConfigError",
    "ConfigSource",
    "Degrees",
    "NonNegative",
    "Ordered",
    "Positive",
    "Range",
    "Signed",
    "add_config_arguments",
    "apply_overrides",
    "from_mapping",
    "parse_override",
    "project",
    "read_yaml",
]
