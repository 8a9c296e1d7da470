"""Stand-in episode runners for the evaluation tests (imported by name inside worker processes)."""

import os
import time
from dataclasses import dataclass, field


@dataclass
class FakeOutcome:
    success: bool
    poured_fraction: float
    spilled_fraction: float = 0.0
    failure_reason: str | None = None
    phase_times: dict = field(default_factory=dict)
    target: str | None = None
    objects: str | None = None
    families: dict = field(default_factory=dict)
    precision: str | None = None  # the precision the runner was handed

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def run(seed: int, perception: str = "oracle", target=None, objects: str = "train", precision: str = "auto", **_):
    """Succeeds except on seeds divisible by 4 (which spill); seed 7 with perception 'crash' kills its worker,
    seed 5 with 'raise' and every seed with 'broken' raise, and 'slow' takes 0.5 s per episode. Even seeds pour
    from a 'wine' bottle into a 'mug' cup, odd seeds from a 'jar' into a 'straight' bowl."""
    if seed == 7 and perception == "crash":
        os._exit(3)  # a hard crash: no exception, the process just dies
    if (seed == 5 and perception == "raise") or perception == "broken":
        raise RuntimeError(f"boom at seed {seed}")
    if perception == "slow":
        time.sleep(0.5)
    kind = "cup" if seed % 2 == 0 else "bowl"
    families = {"bottle": "wine", "cup": "mug"} if seed % 2 == 0 else {"bottle": "jar", "bowl": "straight"}
    scene = {"target": kind, "objects": objects, "families": {**families, "knife_2": "chef"}, "precision": precision}
    if seed % 4 == 0:
        return FakeOutcome(False, 0.3, 0.6, "spilled", {"pour": 3.0}, **scene)
    return FakeOutcome(True, 0.9 + 0.01 * (seed % 3), 0.02, None, {"pour": 2.0}, **scene)


@dataclass
class EchoOutcome(FakeOutcome):
    config: str | None = None
    config_overrides: list = field(default_factory=list)


def run_echo_config(seed: int, perception: str = "oracle", config=None, config_overrides=(), **_):
    """Succeeds, and says which scene file and overrides it was handed."""
    return EchoOutcome(True, 0.9, config=None if config is None else str(config),
                       config_overrides=list(config_overrides))
