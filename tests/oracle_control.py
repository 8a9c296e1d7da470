"""The controller's parts on a reset simulator's scene, on targets from the oracle's masks: for tests that plan
and move the real arm."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from control.actions import PhaseActions
from control.candidates import CandidatePlanner
from control.ik import DifferentialIK
from control.ik_model import build_ik_model
from control.pour_planning import PourPlanner
from control.sequencer_params import SequencerParams
from control.servo import actuator_velocity_limits
from control.skills import Skills
from perception.geometry import TaskTargets
from pour.episode import targets_from_frame
from pour.scene import franka_spec, load_control_params, load_geometry_params
from pour.oracle import oracle_objects
from sim import KitchenSim, TaskConfig

FRANKA = franka_spec(TaskConfig.load())
CONTROL = load_control_params(TaskConfig.load())
GEOMETRY = load_geometry_params(TaskConfig.load())


@dataclass
class OracleControl:
    """What the sequencer builds for a run: the targets, the IK, the planner (with its pour planner), the skills
    and the arm's actions on them."""

    targets: TaskTargets
    ik: DifferentialIK
    planner: CandidatePlanner
    skills: Skills
    actions: PhaseActions


def oracle_control(sim: KitchenSim, params: SequencerParams = CONTROL.sequencer) -> OracleControl:
    """The controller's parts for the reset `sim`'s scene, ready to plan and run."""
    frame = sim.render(rgb=False)
    base = np.asarray(sim.config.robot.base_position)
    targets = targets_from_frame(frame, oracle_objects(frame.labels), sim.scene.target, base, GEOMETRY)
    ik = DifferentialIK(build_ik_model(sim.scene.spec, FRANKA, obstacles=targets.obstacles), CONTROL.ik, FRANKA,
                        q0=sim.arm_qpos(),
                        velocity_limits=actuator_velocity_limits(sim.model, FRANKA,
                                                                 CONTROL.ik.actuator_speed_headroom))
    pour = PourPlanner(ik, params, CONTROL.skills, FRANKA, base)
    skills = Skills(sim, ik, CONTROL.skills, FRANKA)
    return OracleControl(targets, ik, CandidatePlanner(ik, targets, base, params, FRANKA, pour), skills,
                         PhaseActions(skills, ik, params, FRANKA))
