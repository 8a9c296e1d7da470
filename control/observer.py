"""What an episode's controller reports while it runs, to whoever watches (a recorder, a timer, nobody)."""

from __future__ import annotations

from typing import Protocol


class EpisodeObserver(Protocol):
    """Called by the sequencer and the skills; every method returns at once and changes nothing in the run."""

    def on_phase(self, name: str) -> None:
        """A sequencer phase (approach, grasp, ..., retreat) begins now."""

    def on_tracking(self, position_error: float, rotation_error: float) -> None:
        """The commanded tool pose's error after a control step: m and rad."""


class NullObserver:
    """Watches nothing."""

    def on_phase(self, name: str) -> None:
        pass

    def on_tracking(self, position_error: float, rotation_error: float) -> None:
        pass
