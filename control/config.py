"""The controller's whole tuning (the sequencer's, the skills', the IK's and the joint-space planner's
parameters) and the pour task's verdict, read together."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from control.ik import IKParams
from control.planning.params import PlanningParams
from control.sequencer_params import SequencerParams
from control.skills import SkillParams
from control.task import VerdictParams
from strict_config import ConfigError, NonNegative, from_mapping

SECTIONS = ("sequencer", "skills", "ik", "verdict", "planning")


@dataclass(frozen=True)
class ControlParams:
    sequencer: SequencerParams
    skills: SkillParams
    ik: IKParams
    verdict: VerdictParams
    planning: PlanningParams

    @staticmethod
    def from_mapping(raw: Mapping[str, Mapping[str, Any]],
                     shared: Mapping[str, tuple[Any, str]] | None = None) -> "ControlParams":
        """From the scene YAML's `sequencer:`, `skills:`, `ik:`, `verdict:` and `planning:` sections (every number
        >= 0 unless its field is `Signed`); `shared` gives the sequencer's fields that another section owns
        (dotted name -> (value, key path)). Raises `strict_config.ConfigError` naming the key."""
        for section in SECTIONS:
            if section not in raw:
                raise ConfigError(section, "is missing",
                                  "add the section (the shipped scenes/kitchen_pour.yaml has it)")
        return ControlParams(from_mapping(SequencerParams, raw["sequencer"], "sequencer", shared, NonNegative),
                             from_mapping(SkillParams, raw["skills"], "skills", numbers=NonNegative),
                             from_mapping(IKParams, raw["ik"], "ik", numbers=NonNegative),
                             from_mapping(VerdictParams, raw["verdict"], "verdict", numbers=NonNegative),
                             from_mapping(PlanningParams, raw["planning"], "planning", numbers=NonNegative))
