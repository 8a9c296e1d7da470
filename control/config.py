"""The controller's whole tuning (the sequencer's, the skills', the IK's and the joint-space planner's
parameters) and the pour task's verdict, read together."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from control.ik import IKParams
from control.params import params_from_mapping
from control.planning.params import PlanningParams
from control.sequencer_params import SequencerParams
from control.skills import SkillParams
from control.task import VerdictParams


@dataclass(frozen=True)
class ControlParams:
    sequencer: SequencerParams
    skills: SkillParams
    ik: IKParams
    verdict: VerdictParams
    planning: PlanningParams

    @staticmethod
    def from_mapping(raw: Mapping[str, Mapping[str, Any]]) -> "ControlParams":
        """From the scene YAML's `sequencer:`, `skills:`, `ik:`, `verdict:` and `planning:` sections; raises
        ValueError naming the key."""
        for section in ("sequencer", "skills", "ik", "verdict", "planning"):
            if section not in raw:
                raise ValueError(f"missing the {section}: section")
        return ControlParams(params_from_mapping(SequencerParams, raw["sequencer"], "sequencer"),
                             params_from_mapping(SkillParams, raw["skills"], "skills"),
                             params_from_mapping(IKParams, raw["ik"], "ik"),
                             params_from_mapping(VerdictParams, raw["verdict"], "verdict"),
                             params_from_mapping(PlanningParams, raw["planning"], "planning"))
