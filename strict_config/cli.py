"""The command-line flags of every command that builds a scene: `--config FILE` and `--set key.path=value`."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_config_arguments(parser: argparse.ArgumentParser, default: Path) -> None:
    """Add `--config` (the scene file, default `default`) and `--set` (repeatable) to `parser`."""
    parser.add_argument("--config", type=Path, default=None, metavar="FILE",
                        help=f"scene file (default {default.parent.name}/{default.name})")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY.PATH=VALUE",
                        help="override one key of the scene file, the value read as YAML (repeatable), e.g. "
                             "--set liquid.particle_count=20 --set task.distractor_count=[0,1]")
