"""The joint-space planner's and the trajectories' tuning; its one owner is the scene YAML's `planning:` section."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PlanningParams:
    """Joint-space planning (OMPL) and time parameterisation (ruckig) of the free-space motions.

    enabled: plan the free-space motions in joint space and time-parameterise them; off, they are the minimum-jerk
    joint lines and straight tool lines they were before (the same YAML can then be compared side by side).
    clearance (m): the gap the planned arm keeps from every obstacle (below the IK's `min_distance`, so that the
    IK's own goal configurations are valid). proximal_clearance (m): the same for the upper arm (links 2-3),
    which the IK does not watch. joint_margin (rad): kept from each joint limit. check_step (rad): the longest
    joint-space step (Euclidean over the 7 joints) between two collision checks of a segment. range (rad):
    RRT-Connect's longest extension. max_checks: the planner's budget of collision checks per motion (a count,
    not a time, so that a planning call ends the same way on any machine); time_limit (s of wall clock): a
    safety stop on top of it. seed: the OMPL random seed of an episode's first planning call (each later call
    of the episode adds one). goal_seeds: IK seeds tried for a goal pose (the nominal one, then random ones
    within goal_seed_spread rad of it); goal_tolerance (m): the IK residual a goal configuration may keep;
    goal_max_iterations: the IK solve's iteration limit for each of them.
    carry_max_tilt (rad): how far from upright a planned motion may tilt a held bottle.
    velocity_headroom: the trajectories' velocity limit per joint as this share of what the position actuators
    sustain against the joints' damping (`control.servo.actuator_velocity_limits`; the IK asks at most
    `ik.actuator_speed_headroom` of it). max_acceleration (rad/s^2) and max_jerk (rad/s^3), per arm joint: the
    trajectories' other limits. settle_time (s): held at the end of a planned trajectory (which ends at rest)
    before the next motion. line_tolerance (m): how far from the straight line the tool of a planned straight
    move (the approach's descent from its first pose to the pregrasp, a timed joint segment) may stray; one
    that strays further runs as the differential IK's line.
    """

    enabled: bool
    clearance: float
    proximal_clearance: float
    joint_margin: float
    check_step: float
    range: float
    max_checks: int
    time_limit: float
    seed: int
    goal_seeds: int
    goal_seed_spread: float
    goal_tolerance: float
    goal_max_iterations: int  # of the IK's solve for each goal seed
    carry_max_tilt: float
    velocity_headroom: float
    max_acceleration: tuple[float, ...]
    max_jerk: tuple[float, ...]
    settle_time: float
    line_tolerance: float

    def __post_init__(self):
        for name in ("clearance", "proximal_clearance", "check_step", "range", "time_limit", "goal_seed_spread",
                     "goal_tolerance", "carry_max_tilt", "line_tolerance"):
            if not getattr(self, name) > 0:
                raise ValueError(f"planning.{name} must be positive, got {getattr(self, name)}")
        if not 0 < self.velocity_headroom <= 1:
            raise ValueError(f"planning.velocity_headroom must be in (0, 1], got {self.velocity_headroom}")
        if self.joint_margin < 0 or self.max_checks < 1 or self.goal_seeds < 1:
            raise ValueError("planning.joint_margin must be >= 0, planning.max_checks and planning.goal_seeds >= 1")
        for name in ("max_acceleration", "max_jerk"):
            values = getattr(self, name)
            if len(values) != 7 or any(not v > 0 for v in values):
                raise ValueError(f"planning.{name} must list 7 positive values (one per arm joint), got {values}")
