"""The phases of a pick-and-pour, and what each means for the simulator, as data.

`Phase` names every phase the controller runs (its value is the string records, phase logs and disturbance
moments carry). `PHASE_SIMULATION` says, for each, how the liquid may be simulated and whether the physics may
take the scene's coarser `physics.quiet_timestep`; the episode reads it before each phase begins
(`pour.episode`). Control only states the facts about its phases; it simulates nothing.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping


class Phase(str, enum.Enum):
    """A phase of the pick-and-pour, in the order a run visits them (`back_off` only after a failed attempt)."""

    APPROACH = "approach"
    GRASP = "grasp"
    VERIFY = "verify"  # the short lift that checks the bottle follows the hand
    BACK_OFF = "back_off"  # after a failed attempt: open, withdraw, back to the start
    LIFT = "lift"
    LOOK = "look"  # the closed loop's look at the container before the pour
    TRANSPORT = "transport"
    TILT = "tilt"
    HOLD = "hold"  # at full tilt until the flow stops
    UNTILT = "untilt"
    RETURN = "return"
    PLACE = "place"
    RETREAT = "retreat"

    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)


class LiquidMode(enum.Enum):
    """How a simulator may carry the liquid through a phase (each mode only where the scene's `liquid:` section
    allows it; otherwise the liquid is free)."""

    FREE = "free"  # every particle simulated
    RIDE = "ride"  # rigidly with the upright bottle (`liquid.ride_while_still`)
    RIDE_INTO_TILT = "ride_into_tilt"  # riding on until the bottle is `liquid.ride_into_tilt` from upright
    REST = "rest"  # what has come to rest stays with its vessel (`liquid.rest_after_pour`)


@dataclass(frozen=True)
class PhaseSimulation:
    """What one phase needs of the simulator: the liquid's mode and whether its physics may step at the scene's
    `physics.quiet_timestep` (no liquid flows and no finger contact forms in it) instead of the model's."""

    liquid: LiquidMode
    quiet_timestep: bool


_F, _R, _T, _S = LiquidMode.FREE, LiquidMode.RIDE, LiquidMode.RIDE_INTO_TILT, LiquidMode.REST

# From the fingers' closing to the tilt the hand keeps the bottle upright: nothing makes the liquid flow, so it
# may ride (a grasp that knocks the bottle over, or a verify lift it falls from, is where it flows again; the
# back-off follows such a failure). After the flow has stopped (the hold ends when no particle has left the
# bottle for a while) what has come to rest stays in the container or the bottle. Coarser steps where no liquid
# flows: the approach (the liquid asleep in the standing bottle), the carry once the fingers hold the bottle,
# and after the flow; the grasp keeps the finer step (the fingers' contacts form in it), the look and the
# back-off too, and so do the tilt and the hold (the flow). In the carry, 4 ms steps soften the grip's contacts
# (8 ms time constant) but add at most 0.8 mm to the bottle's 1-11 mm creep down the fingers from the lift to
# the tilt.
PHASE_SIMULATION: Mapping[Phase, PhaseSimulation] = MappingProxyType({
    Phase.APPROACH: PhaseSimulation(_F, quiet_timestep=True),
    Phase.GRASP: PhaseSimulation(_R, quiet_timestep=False),
    Phase.VERIFY: PhaseSimulation(_R, quiet_timestep=True),
    Phase.BACK_OFF: PhaseSimulation(_F, quiet_timestep=False),
    Phase.LIFT: PhaseSimulation(_R, quiet_timestep=True),
    Phase.LOOK: PhaseSimulation(_R, quiet_timestep=False),
    Phase.TRANSPORT: PhaseSimulation(_R, quiet_timestep=True),
    Phase.TILT: PhaseSimulation(_T, quiet_timestep=False),
    Phase.HOLD: PhaseSimulation(_F, quiet_timestep=False),
    Phase.UNTILT: PhaseSimulation(_S, quiet_timestep=True),
    Phase.RETURN: PhaseSimulation(_S, quiet_timestep=True),
    Phase.PLACE: PhaseSimulation(_S, quiet_timestep=True),
    Phase.RETREAT: PhaseSimulation(_S, quiet_timestep=True),
})
