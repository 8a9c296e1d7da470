"""The controller's whole tuning: the sequencer's, the skills' and the IK's parameters, read together."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from control.ik import IKParams
from control.params import params_from_mapping
from control.sequencer import SequencerParams
from control.skills import SkillParams


@dataclass(frozen=True)
class ControlParams:
    sequencer: SequencerParams
    skills: SkillParams
    ik: IKParams

    @staticmethod
    def from_mapping(raw: Mapping[str, Mapping[str, Any]]) -> "ControlParams":
        """From the scene YAML's `sequencer:`, `skills:` and `ik:` sections; raises ValueError naming the key."""
        for section in ("sequencer", "skills", "ik"):
            if section not in raw:
                raise ValueError(f"missing the {section}: section")
        return ControlParams(params_from_mapping(SequencerParams, raw["sequencer"], "sequencer"),
                             params_from_mapping(SkillParams, raw["skills"], "skills"),
                             params_from_mapping(IKParams, raw["ik"], "ik"))
