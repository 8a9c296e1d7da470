"""The outcome record of one pick-and-pour episode."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

FAILURE_REASONS = ("no_grasp_target", "no_pour_target", "ik_infeasible", "grasp_failed", "grasp_slipped",
                   "spilled", "sim_unstable", "timeout")


@dataclass
class EpisodeOutcome:
    """What happened: success, where the liquid went, how long each phase took (s of simulated time), why it
    failed (one of FAILURE_REASONS, or None), and how closely the tool tracked its targets (m, rad).

    `success` is False exactly when `failure_reason` is set. A dropped bottle (`bottle_dropped`) is always a
    failure, reported as `grasp_slipped` (the bottle left the hand) unless an earlier cause was named.

    On a success `failure_detail` may hold non-fatal warnings (e.g. a retreat the IK could not complete after
    the bottle stood released). `ik_time_ms` summarises the wall-clock cost of one IK step.
    """

    success: bool
    poured_fraction: float = 0.0
    spilled_fraction: float = 0.0
    in_bottle_fraction: float = 1.0
    failure_reason: str | None = None
    failure_detail: str = ""
    phase_times: dict[str, float] = field(default_factory=dict)
    tracking: dict[str, float] = field(default_factory=dict)
    ik_time_ms: dict[str, float] = field(default_factory=dict)
    bottle_dropped: bool = False
    seed: int | None = None
    target: str | None = None
    wall_time: float = 0.0
    perception: str | None = None
    perception_precision: str | None = None  # the network's compute precision ("fp32" / "bf16"); None for oracle
    detections: list[dict[str, Any]] = field(default_factory=list)  # class_name, score, box (pixels)
    targets: dict[str, Any] = field(default_factory=dict)  # grasp / mouth / pour point, opening (m, world)
    objects: str | None = None  # the object family set the scene drew from ("train", "novel", "primitives")
    families: dict[str, str] = field(default_factory=dict)  # scene object name -> its shape family

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def key(self) -> tuple:
        """The deterministic part of the outcome (no wall-clock figures), for same-seed comparisons."""
        return (self.success, round(self.poured_fraction, 6), round(self.spilled_fraction, 6), self.failure_reason,
                tuple(sorted((k, round(v, 6)) for k, v in self.phase_times.items())))
