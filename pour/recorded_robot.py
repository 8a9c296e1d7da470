"""The simulator as the controller's robot interface, logging the episode to an `EpisodeRecorder` as physics
advances (pour/recorder.py)."""

from __future__ import annotations

import numpy as np

from control.phases import Phase
from pour.recorder import EpisodeRecorder

POUR_PHASE = Phase.TILT  # the phase whose start clears what would cover the stream


def _phase_name(phase: object) -> str:
    """A phase's name, for a plain name or an enum member of names."""
    value = getattr(phase, "value", phase)
    return str(value)


class RecordedRobot:
    """The simulator, logging the episode as physics advances.

    Every `period` seconds of simulated time it logs the moving bodies, the liquid, the tool path, joint
    positions, gripper width (mm), liquid fractions and the latest Cartesian tracking error the skills reported
    (measured tool pose vs the motion's target; none during joint-space moves). Everything else is forwarded to
    the wrapped simulator unchanged, so control behaves exactly the same.
    """

    def __init__(self, sim, recorder: EpisodeRecorder, tool_site: str, period: float = 0.05):
        self._sim = sim
        self.recorder = recorder
        self.model, self.data = sim.model, sim.data
        self._tool_site = sim.model.site(tool_site).id
        self._period = period
        self._next_log = sim.data.time + period  # simulated s: the timestep may change between phases
        self._tracking: tuple[float, float] | None = None

    def __getattr__(self, name):  # set_control, arm_qpos, gripper_width, instability, liquid_metrics, ...
        return getattr(self._sim, name)

    def on_tracking(self, position_error: float, rotation_error: float) -> None:
        """Called by the skills with the tool's pose error (m, rad) at each Cartesian control step."""
        self._tracking = (position_error, rotation_error)

    def on_phase(self, name) -> None:
        phase = _phase_name(name)
        self.recorder.set_time(self.data.time)
        if phase == POUR_PHASE:
            self.recorder.start_pour()
        self.recorder.log_text(f"{self.data.time:6.2f} s  phase {phase}")

    def on_phase_end(self, name) -> None:
        pass  # the next phase's line (or the outcome) marks it

    def on_attempt(self, attempt) -> None:
        """A pick-up attempt (`control.outcome.GraspAttempt`) ended: a phase-log line (a warning when it failed)."""
        self.recorder.set_time(self.data.time)
        how = attempt.describe_plan()
        t = self.data.time
        if attempt.failure_reason is None:
            self.recorder.log_text(f"{t:6.2f} s  attempt {attempt.number}: holding the bottle ({how})")
        else:
            self.recorder.log_text(f"{t:6.2f} s  attempt {attempt.number} failed in {attempt.phase}: "
                                   f"{attempt.failure_reason.value}, {attempt.detail} ({how})", level="WARN")

    def on_pour_placement(self, placement) -> None:
        """The tilt begins from `placement` (`control.outcome.PourPlacement`): a phase-log line."""
        self.recorder.set_time(self.data.time)
        self.recorder.log_text(f"{self.data.time:6.2f} s  {placement.describe()}")

    def step(self, n_steps: int = 1) -> None:
        for _ in range(int(n_steps)):
            self._sim.step(1)
            if self.data.time >= self._next_log - 1e-9:
                while self._next_log <= self.data.time + 1e-9:
                    self._next_log += self._period
                self.log_now()

    def log_now(self) -> None:
        d = self.data
        metrics = self._sim.liquid_metrics()
        scalars = {"metrics/poured_fraction": metrics.poured_fraction,
                   "metrics/spilled_fraction": metrics.spilled_fraction,
                   "metrics/in_bottle_fraction": metrics.in_bottle_fraction,
                   "metrics/in_flight_fraction": metrics.in_flight_fraction,
                   "robot/gripper_width_mm": 1000.0 * self._sim.gripper_width()}
        for i, q in enumerate(self._sim.arm_qpos()):
            scalars[f"robot/joints/q{i + 1}"] = q
        if self._tracking is not None:
            scalars["control/tool_position_error_mm"] = 1000 * self._tracking[0]
            scalars["control/tool_rotation_error_deg"] = float(np.degrees(self._tracking[1]))
            self._tracking = None
        self.recorder.log_state(d, d.site_xpos[self._tool_site], scalars)
