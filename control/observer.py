"""What an episode's controller reports while it runs, to whoever watches (a recorder, a timer, nobody)."""

from __future__ import annotations

from typing import Protocol

from control.outcome import GraspAttempt, PourPlacement
from control.phases import Phase


class EpisodeObserver(Protocol):
    """Called by the sequencer and the skills; every method returns at once and changes nothing in the run."""

    def on_phase(self, name: Phase) -> None:
        """A sequencer phase (approach, grasp, ..., retreat) begins now; its value is its name as records carry it."""

    def on_phase_end(self, name: Phase) -> None:
        """That phase has ended now (whether it succeeded or not)."""

    def on_tracking(self, position_error: float, rotation_error: float) -> None:
        """The commanded tool pose's error after a control step: m and rad."""

    def on_attempt(self, attempt: GraspAttempt) -> None:
        """A try at picking the bottle up has ended (held, or failed and about to be retried or given up)."""

    def on_pour_placement(self, placement: PourPlacement) -> None:
        """The tilt is about to begin from this placement (the plan's, or the one planned again at the look)."""


class NullObserver:
    """Watches nothing."""

    def on_phase(self, name: Phase) -> None:
        pass

    def on_phase_end(self, name: Phase) -> None:
        pass

    def on_tracking(self, position_error: float, rotation_error: float) -> None:
        pass

    def on_attempt(self, attempt: GraspAttempt) -> None:
        pass

    def on_pour_placement(self, placement: PourPlacement) -> None:
        pass


class ObserverGroup:
    """Tells every one of its observers, in order."""

    def __init__(self, *observers: EpisodeObserver) -> None:
        self.observers = observers

    def on_phase(self, name: Phase) -> None:
        for o in self.observers:
            o.on_phase(name)

    def on_phase_end(self, name: Phase) -> None:
        for o in self.observers:
            o.on_phase_end(name)

    def on_tracking(self, position_error: float, rotation_error: float) -> None:
        for o in self.observers:
            o.on_tracking(position_error, rotation_error)

    def on_attempt(self, attempt: GraspAttempt) -> None:
        for o in self.observers:
            o.on_attempt(attempt)

    def on_pour_placement(self, placement: PourPlacement) -> None:
        for o in self.observers:
            o.on_pour_placement(placement)
