"""The put-away task's section of the scene file (`put_away:`), read by the one strict reader."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Literal

from control.put_away_types import PutAwayMotionParams
from perception.handle_grasp import HandleGraspParams
from pour.put_away.verdict import VerdictParams
from sim import TaskConfig
from strict_config import Between, ConfigError, NonNegative, Ordered, Positive, from_mapping


@dataclass(frozen=True)
class PutAwayConfig:
    """The scene YAML's `put_away:` section (every number >= 0): which tools go into which containers, the
    handle grasp's, the motions' and the verdict's tuning, and the task's physics (s, m, m/s)."""

    tools: tuple[str, ...]  # object classes an episode picks its tool from
    containers: tuple[str, ...]  # and its container
    dipping_tools: tuple[str, ...]  # tool classes whose far end dips into the container at the release
    distractor_count: Annotated[tuple[int, int], Ordered]  # other tools besides, inclusive
    handle: HandleGraspParams
    motion: PutAwayMotionParams
    verdict: VerdictParams
    rest_wait: float  # s of physics after the retreat for the tool to come to rest
    episode_time_limit: Annotated[float, Positive]  # s of simulated time
    tool_condim: Literal[1, 3, 4, 6]  # the tool's contacts' dimensionality (4: torsional friction)
    elliptic_cone: bool  # the held tool's friction cones: elliptic, else the scene's
    impratio: Annotated[float, Between(1.0)]  # frictional / normal constraint impedance ratio for this task
    grip_force: float  # N per finger on the handle (0: the scene's finger gain as it is)
    noslip_iterations: int  # MuJoCo's no-slip solver passes for this task (0: none)
    relook_min_shift: float  # m: the second look re-plans the place when the opening moved more than this

    @staticmethod
    def from_task_config(config: TaskConfig) -> "PutAwayConfig":
        """From `config.put_away`, the joint move's via posture from `sequencer.approach.ready_q`; raises
        SceneConfigError (one line: file, key path, fix)."""
        from pour.scene import load_control_params

        ready_q = load_control_params(config).sequencer.approach.ready_q
        shared = {"motion.via_q": (ready_q, "sequencer.approach.ready_q")}
        try:
            out = from_mapping(PutAwayConfig, config.put_away, "put_away", shared, NonNegative)
            for key, names in (("put_away.tools", out.tools), ("put_away.containers", out.containers)):
                for name in names:
                    if name not in config.objects:
                        raise ConfigError(key, f"names object '{name}', but 'objects' defines only "
                                          f"{sorted(config.objects)}", "add its parameter block or choose one of those")
                if not names:
                    raise ConfigError(key, "is empty", "name at least one object class")
        except ConfigError as err:
            raise config.locate(err) from None
        return out
