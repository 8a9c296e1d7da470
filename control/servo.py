"""Joint servo: turn a commanded joint trajectory into position-actuator targets with feed-forward.

The kitchen Franka's position actuators apply tau = kp (ctrl - q); the joints also have viscous damping and the
links body gravity compensation. Commanding ctrl = q_des + (D qdot_des + qfrc_bias - qfrc_gravcomp) / kp cancels
the damping lag during motion and the residual sag at rest, so the arm tracks q_des closely. A timed trajectory
that knows its accelerations (a planned joint path) also has the arm's inertia torque M(q) qddot_des fed forward,
so that its acceleration phases do not lag either. Between two IK updates the target is interpolated linearly at
the physics rate.
"""

from __future__ import annotations

import mujoco
import numpy as np

from control.franka import FrankaSpec
from control.robot import RobotInterface


def actuator_velocity_limits(model, franka: FrankaSpec, headroom: float) -> np.ndarray:
    """Joint speeds (rad/s) the position actuators can sustain against the joints' viscous damping:
    min(datasheet limit, headroom * force limit / damping). In the kitchen model these (about 0.7 rad/s for
    joints 1-4, 0.96 for 5-7) are below the Franka's datasheet limits."""
    dof = np.array([model.jnt_dofadr[model.joint(j).id] for j in franka.arm_joints])
    act = np.array([model.actuator(a).id for a in franka.arm_actuators])
    force = np.abs(model.actuator_forcerange[act]).min(axis=1)
    damping = np.maximum(model.dof_damping[dof], 1e-9)
    return np.minimum(np.asarray(franka.velocity_limits), headroom * force / damping)


class JointServo:
    """Streams interpolated, feed-forward-corrected arm targets and a gripper target to the robot."""

    def __init__(self, robot: RobotInterface, franka: FrankaSpec):
        m = robot.model
        self.robot = robot
        self.dof = np.array([m.jnt_dofadr[m.joint(j).id] for j in franka.arm_joints])
        # a slice reads the state without the copy of fancy indexing, once per physics step
        contiguous = np.array_equal(self.dof, np.arange(self.dof[0], self.dof[0] + len(self.dof)))
        self._dofs = slice(int(self.dof[0]), int(self.dof[-1]) + 1) if contiguous else self.dof
        act = np.array([m.actuator(a).id for a in franka.arm_actuators])
        self.kp = m.actuator_gainprm[act, 0].copy()
        self.ctrl_range = m.actuator_ctrlrange[act].copy()
        self._ctrl_low, self._ctrl_high = self.ctrl_range[:, 0].copy(), self.ctrl_range[:, 1].copy()
        self.damping = m.dof_damping[self.dof].copy()
        self.gripper_width = franka.finger_open_width

    def track(self, q_from: np.ndarray, q_to: np.ndarray, duration: float,
              acceleration: np.ndarray | None = None) -> None:
        """Move the target from q_from to q_to over `duration` s (linear), stepping physics meanwhile (at the
        model's timestep when the call begins: the simulator may change it between phases). `acceleration`
        (rad/s^2 per arm joint, the trajectory's over the period) marks a timed trajectory: its inertia torque
        is fed forward too, and the arm is at `q_to` at the period's end."""
        timestep = float(self.robot.model.opt.timestep)
        n = max(1, int(round(duration / timestep)))
        q_from, q_to = np.asarray(q_from, dtype=float), np.asarray(q_to, dtype=float)
        qd = (q_to - q_from) / (n * timestep)
        damping = self.damping * qd  # fixed through the period: a physics step then costs one bias read
        # A physics step's command moves the arm to it within that step (the feed-forward cancels the lag), so
        # that a timed trajectory, whose samples are where the arm should be at the end of each period, is
        # commanded one step behind: the arm then is at each sample at its time, not a step early.
        lag = 0
        if acceleration is not None:
            damping = damping + self.inertia_torque(np.asarray(acceleration, dtype=float))
            lag = 1
        for i in range(1, n + 1):
            self.send(q_from + (q_to - q_from) * ((i - lag) / n), damping)
            self.robot.step(1)

    def inertia_torque(self, acceleration: np.ndarray) -> np.ndarray:
        """The arm joints' torques (N m) that give them `acceleration` (rad/s^2) from rest of the others: the
        arm's rows of M(q) times it, M from the last physics step (whatever the arm carries included)."""
        m, d = self.robot.model, self.robot.data
        qdd = np.zeros(m.nv)
        qdd[self.dof] = acceleration
        out = np.empty(m.nv)
        mujoco.mj_mulM(m, d, out, qdd)
        return out[self.dof]

    def send(self, q_des: np.ndarray, damping_torque: np.ndarray) -> None:
        """Write one actuator command for the desired joint angles (rad): q_des plus the feed-forward torque
        (N m), the joints' damping at the desired speed (`damping_torque`) and the bias forces gravity
        compensation leaves, over the position gain."""
        d, dofs = self.robot.data, self._dofs
        ctrl = q_des + (damping_torque + d.qfrc_bias[dofs] - d.qfrc_gravcomp[dofs]) / self.kp
        self.robot.set_control(np.minimum(np.maximum(ctrl, self._ctrl_low), self._ctrl_high), self.gripper_width)
