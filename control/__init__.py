"""Control: mink differential IK on the Franka's tool frame, smooth SE(3) motions, skills and the pick-and-pour
sequencer. Works on a `mujoco.MjModel` / `MjData` through the small `RobotInterface` protocol; it imports neither
`sim` nor `perception`.
"""

from control.config import ControlParams
from control.franka import FrankaSpec
from control.ik import DifferentialIK, IKReport
from control.ik_model import build_ik_model
from control.motion import LinearMotion, PourMotion, min_jerk
from control.observer import EpisodeObserver, NullObserver
from control.outcome import FAILURE_REASONS, ControlRun, FailureReason, PlanInfeasible, PourResult
from control.plan import PourPlan
from control.robot import RobotInterface
from control.phases import PHASE_SIMULATION, Phase
from control.sequencer import PickAndPour
from control.sequencer_params import SequencerParams
from control.servo import JointServo
from control.skills import SkillResult, Skills
from control.task import PourTask, VerdictParams

__all__ = [
    "ControlParams",
    "ControlRun",
    "DifferentialIK",
    "EpisodeObserver",
    "FAILURE_REASONS",
    "FailureReason",
    "FrankaSpec",
    "IKReport",
    "JointServo",
    "LinearMotion",
    "NullObserver",
    "PHASE_SIMULATION",
    "Phase",
    "PickAndPour",
    "PlanInfeasible",
    "PourMotion",
    "PourPlan",
    "PourResult",
    "PourTask",
    "RobotInterface",
    "SequencerParams",
    "SkillResult",
    "Skills",
    "VerdictParams",
    "build_ik_model",
    "min_jerk",
]
