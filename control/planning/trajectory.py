"""Time parameterisation of a joint path under per-joint velocity, acceleration and jerk limits (ruckig).

Each straight segment of the path becomes one jerk-limited, time-optimal ruckig trajectory from rest to rest with
the joints phase-synchronised: every joint runs the same normalised profile, so the arm stays on the segment the
planner checked (a blend through the waypoints would leave it), and the segment ends at rest at its waypoint.
The whole is sampled at the control period for the joint servo.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Synchronization, Trajectory

from control.planning.errors import TrajectoryError
from control.planning.path import JointPath


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits: velocity (rad/s), acceleration (rad/s^2), jerk (rad/s^3)."""

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    def __post_init__(self):
        for name in ("velocity", "acceleration", "jerk"):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.ndim != 1 or not np.all(v > 0):
                raise TrajectoryError(f"joint {name} limits must be positive, one per joint; got {v}")
            object.__setattr__(self, name, v)


@dataclass(frozen=True)
class JointTrajectory:
    """A time-parameterised joint path sampled every `dt` s: times (n,) from 0 to `duration` (the last sample
    at the end), positions (n, 7) rad, velocities (n, 7) rad/s, accelerations (n, 7) rad/s^2."""

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    dt: float

    @property
    def duration(self) -> float:
        return float(self.times[-1])


def _segment(q0: np.ndarray, q1: np.ndarray, limits: JointLimits) -> Trajectory:
    n = len(q0)
    inp = InputParameter(n)
    inp.current_position, inp.target_position = list(map(float, q0)), list(map(float, q1))
    inp.current_velocity = inp.current_acceleration = [0.0] * n
    inp.target_velocity = inp.target_acceleration = [0.0] * n
    inp.max_velocity = list(map(float, limits.velocity))
    inp.max_acceleration = list(map(float, limits.acceleration))
    inp.max_jerk = list(map(float, limits.jerk))
    inp.synchronization = Synchronization.Phase
    traj = Trajectory(n)
    result = Ruckig(n).calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        raise TrajectoryError(f"ruckig could not time the segment {np.round(q0, 3)} -> {np.round(q1, 3)}: {result}")
    return traj


def time_parameterise(path: JointPath, limits: JointLimits, dt: float) -> JointTrajectory:
    """The path timed segment by segment under `limits`, sampled every `dt` s (the control period)."""
    if not dt > 0:
        raise TrajectoryError(f"the sampling period must be positive, got {dt}")
    segments = [_segment(a, b, limits) for a, b in zip(path.waypoints[:-1], path.waypoints[1:])
                if np.any(a != b)]
    ends = np.cumsum([0.0] + [s.duration for s in segments])
    total = float(ends[-1])
    n = int(np.ceil(total / dt - 1e-9))
    times = np.minimum(np.arange(n + 1) * dt, total)
    dof = path.waypoints.shape[1]
    pos, vel, acc = np.empty((n + 1, dof)), np.zeros((n + 1, dof)), np.zeros((n + 1, dof))
    pos[:] = path.waypoints[-1]
    if segments:
        which = np.minimum(np.searchsorted(ends, times, side="right") - 1, len(segments) - 1)
        for k, (t, i) in enumerate(zip(times, which)):
            p, v, a = segments[i].at_time(float(t - ends[i]))
            pos[k], vel[k], acc[k] = p, v, a
    pos[0] = path.waypoints[0]
    return JointTrajectory(times=times, positions=pos, velocities=vel, accelerations=acc, dt=float(dt))
