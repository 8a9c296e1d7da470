"""control.phases and the episode's reading of it: what each phase means for the simulator."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from control.phases import PHASE_SIMULATION, LiquidMode, Phase, PhaseSimulation
from pour.episode import simulate_phase


def test_every_phase_has_one_simulation_entry():
    assert set(PHASE_SIMULATION) == set(Phase)


def test_a_phase_formats_as_the_name_records_carry():
    assert f"{Phase.BACK_OFF}: x" == "back_off: x" and str(Phase.TILT) == "tilt"
    assert Phase("hold") is Phase.HOLD and {"untilt": 1}[Phase.UNTILT] == 1


@dataclass(frozen=True)
class Liquid:
    ride_while_still: bool = True
    rest_after_pour: bool = True
    ride_into_tilt: float = 0.3


@dataclass(frozen=True)
class Physics:
    quiet_timestep: float | None = 0.004


@dataclass(frozen=True)
class Config:
    liquid: Liquid = Liquid()
    physics: Physics = Physics()


class SimCalls:
    """What `simulate_phase` asks of a simulator, written down."""

    def __init__(self, config: Config = Config()):
        self.config = config
        self.calls: list[tuple] = []

    def ride_liquid(self, max_tilt=None):
        self.calls.append(("ride", max_tilt))

    def rest_liquid(self):
        self.calls.append(("rest",))

    def release_liquid(self):
        self.calls.append(("release",))

    def set_timestep(self, seconds):
        self.calls.append(("timestep", seconds))


@pytest.mark.parametrize("mode, quiet, expected", [
    (LiquidMode.RIDE, True, [("ride", None), ("timestep", 0.004)]),
    (LiquidMode.RIDE_INTO_TILT, False, [("ride", 0.3), ("timestep", None)]),
    (LiquidMode.REST, True, [("rest",), ("timestep", 0.004)]),
    (LiquidMode.FREE, False, [("release",), ("timestep", None)]),
])
def test_the_episode_sets_the_liquid_mode_and_timestep_a_phase_names(mode, quiet, expected):
    sim = SimCalls()
    simulate_phase(sim, PhaseSimulation(mode, quiet))
    assert sim.calls == expected


@pytest.mark.parametrize("config, mode", [
    (Config(Liquid(ride_while_still=False)), LiquidMode.RIDE),
    (Config(Liquid(ride_while_still=False)), LiquidMode.RIDE_INTO_TILT),
    (Config(Liquid(ride_into_tilt=0.0)), LiquidMode.RIDE_INTO_TILT),
    (Config(Liquid(rest_after_pour=False)), LiquidMode.REST),
])
def test_a_liquid_mode_the_scene_does_not_turn_on_leaves_the_liquid_free(config, mode):
    sim = SimCalls(config)
    simulate_phase(sim, PhaseSimulation(mode, quiet_timestep=True))
    assert sim.calls == [("release",), ("timestep", 0.004)]


def test_without_a_quiet_timestep_every_phase_steps_at_the_models():
    sim = SimCalls(Config(physics=Physics(None)))
    simulate_phase(sim, PHASE_SIMULATION[Phase.APPROACH])
    assert sim.calls[-1] == ("timestep", None)
