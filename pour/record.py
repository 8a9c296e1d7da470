"""The record of one episode: the scene, what perception saw, the targets, and the controller's result.

Built once, when the episode ends (`pour.episode.run_episode`), and never changed: the summary printed by
`run_demo.py`, the evaluation's JSON lines and the recording's outcome property are all its `to_dict()`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from control import PourResult


def _result_field(name: str) -> property:
    return property(lambda self: getattr(self.result, name), doc=f"The controller result's `{name}`.")


@dataclass(frozen=True)
class EpisodeRecord:
    """One episode. seed: the scene's seed; target: the target container's class; perception: the mode
    ("oracle", "affordancenet"); perception_precision: the network's compute precision (None for the oracle);
    objects: the family set; families: scene object name -> its shape family; detections: JSON-ready class
    names, scores and boxes (pixels) of the last look; targets: JSON-ready grasp, mouth, pour point and opening
    (m, world; empty when perception gave none); result: what the controller did; wall_time: the whole episode's
    (s); closed_loop, looks, unchanged_looks, disturbance: whether it looked again, how often it perceived, how
    often a look found the container unmoved, what disturbed it."""

    seed: int
    target: str
    perception: str
    objects: str
    result: PourResult
    families: dict[str, str] = field(default_factory=dict)
    detections: tuple[dict[str, Any], ...] = ()
    targets: dict[str, Any] = field(default_factory=dict)
    perception_precision: str | None = None
    wall_time: float = 0.0
    closed_loop: bool = True  # looked again before the grasp when the world had moved on since the first look
    looks: int = 1  # perceptions of the scene camera (the wrist camera's looks are in each attempt)
    # looks before the pour that found the container's depth as the last perception saw it: targets kept, no
    # perception (not in `looks`)
    unchanged_looks: int = 0
    disturbance: dict[str, Any] | None = None  # pour.disturbance.AppliedDisturbance.to_dict(); None: none asked

    # the result's fields, read through the record (properties, not fields)
    success = _result_field("success")
    poured_fraction = _result_field("poured_fraction")
    spilled_fraction = _result_field("spilled_fraction")
    in_bottle_fraction = _result_field("in_bottle_fraction")
    failure_reason = _result_field("failure_reason")
    failure_detail = _result_field("failure_detail")
    phase_times = _result_field("phase_times")
    tracking = _result_field("tracking")
    ik_time_ms = _result_field("ik_time_ms")
    bottle_dropped = _result_field("bottle_dropped")

    def key(self) -> tuple:
        """The deterministic part (no wall-clock figures), for same-seed comparisons."""
        return self.result.key()

    def to_dict(self) -> dict[str, Any]:
        """The flat JSON record: the result's fields, then the episode's (its wall time the whole episode's)."""
        return {**self.result.to_dict(), "seed": self.seed, "target": self.target, "wall_time": self.wall_time,
                "perception": self.perception, "perception_precision": self.perception_precision,
                "detections": [dict(d) for d in self.detections], "targets": dict(self.targets),
                "objects": self.objects, "families": dict(self.families), "closed_loop": self.closed_loop,
                "looks": self.looks, "unchanged_looks": self.unchanged_looks, "disturbance": self.disturbance}


# What a record measured of the machine rather than of the episode: it differs between two runs of the same seed.
WALL_CLOCK_FIELDS = frozenset({"wall_time", "ik_time_ms", "planning_time_s"})


def without_wall_clock(value: Any) -> Any:
    """A record (a JSON-ready dict, at any depth) without its wall-clock fields (`WALL_CLOCK_FIELDS`): what two
    runs of the same episode on any machine, any number of workers, must agree on."""
    if isinstance(value, dict):
        return {k: without_wall_clock(v) for k, v in value.items() if k not in WALL_CLOCK_FIELDS}
    if isinstance(value, list):
        return [without_wall_clock(v) for v in value]
    return value
