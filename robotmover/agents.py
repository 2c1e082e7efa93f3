"""Scripted agents: action sources that need no trained policy.

They are the floor and the ceiling a learned policy is judged between (``robotmover eval
--agent zero|scripted|random``), and the teleoperation-style baselines build on them.

- :class:`ZeroAgent` outputs zeros: the robot holds its reset pose and the grasp, the base
  stands still. Its tracking score is what doing nothing earns.
- :class:`ScriptedAgent` (SD mode) knows what the policy is not shown: the object's actual pose
  and the reference clip's. It drives the kinematic base so that the object, taken as rigidly
  held, follows the reference: feed-forward on the reference's velocity, feedback on the pose
  error, and the lever-arm term that turns the object's desired twist into the base's. The arm
  holds the grasp (zero arm action); from the open start (``reset.start='open'``) it first
  reaches from the standoff to the grasp and closes the gripper, the base waiting for the contact.
  If the grasp and the set-up are right, this scores close to the best a policy could.
- ``feedforward`` is the same agent without the feedback (``gain_pos = gain_yaw = 0``): the
  best a controller that sees only what the policy sees does with a rigid grasp. It turns the
  target velocity (the policy's observation ``[0:3]``, the reference's world velocity in the
  current object-plane frame) into the base's twist through the lever arm from the base to the
  object's root; with the grasp rigid, that arm is fixed by the arm's joint angles and the grasp
  point, both known to the policy. No memory, so the drift of the object's pose is never taken
  out: the ceiling of a memoryless policy with the paper's observation.
- :class:`RandomAgent` draws uniform actions in [-1, 1]: a way to see the scene move.
- :class:`TeleopAgent` (SD mode) stands in for the paper's two teleoperation baselines, an
  operator who is told the object's target velocity and drives the robot's *root* with it:
  ``teleop_root`` (Teleop-Root: the arm is passively compliant, it gives way to the object's
  load) and ``teleop_root_arm`` (Teleop-Root-Arm: the arm is servoed to the initial contact pose).

Every agent is a callable ``agent(obs) -> actions`` ([num_envs, num_actions] torch tensor on the
env's device), the same signature as rsl-rl's inference policy, so evaluation and playback take
either. Agents read the env's Warp buffers through zero-copy torch views; nothing is copied to
the host.
"""

from __future__ import annotations

import math

__all__ = ["AGENTS", "RandomAgent", "ScriptedAgent", "TeleopAgent", "ZeroAgent", "make_agent"]

AGENTS = ("zero", "scripted", "feedforward", "random", "teleop_root", "teleop_root_arm")
"""Names ``make_agent`` and the CLI's ``--agent`` accept."""

TELEOP_ROOT_COMPLIANCE = 0.9
"""Teleop-Root's arm compliance: it resists deflection with a tenth of the servo's stiffness."""


class ZeroAgent:
    """All-zero actions: hold the reset pose (SD: base still; FD: joints at their nominal targets)."""

    def __init__(self, env):
        import torch

        self._zeros = torch.zeros(env.num_envs, env.num_actions, device=env.torch_device)

    def __call__(self, obs):
        return self._zeros


class RandomAgent:
    """Uniform random actions in [-1, 1] (before the env's scaling), seeded."""

    def __init__(self, env, seed: int = 0):
        import torch

        self._shape = (env.num_envs, env.num_actions)
        self._gen = torch.Generator(device=env.torch_device).manual_seed(int(seed))
        self._device = env.torch_device

    def __call__(self, obs):
        import torch

        return torch.rand(self._shape, generator=self._gen, device=self._device) * 2.0 - 1.0


def _heading(q):
    """Yaw of the body x axis for (x, y, z, w) quaternions, [..., 4] -> [...]."""
    import torch

    x, y, z, w = q.unbind(-1)
    # x axis of the rotation matrix: (1 - 2(y^2 + z^2), 2(xy + wz), 2(xz - wy))
    return torch.atan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))


def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class ScriptedAgent:
    """Full-knowledge tracker for SD mode: the base moves so the held object follows the reference.

    With the object taken as rigidly held, a desired object twist (v_o, w) at the object root
    needs the base twist ``v_b = v_o + w x (p_b - p_o)``, ``w_b = w``. The desired twist is the
    reference's velocity plus proportional feedback on the position and heading error
    (``gain_pos`` [1/s], ``gain_yaw`` [1/s]; a heading gain of 3/s halves the heading error of 1/s on
    the stick, 0.21 -> 0.09 rad, and lifts the chair and table too: docs/results.md section 1); in worlds driven by a user command
    (``env.set_command``) it is the command's velocity. The base command is expressed in the
    robot-plane frame and divided by the env's action scale (so it is clipped where a policy's
    action would be). It reads poses only: velocities jitter with the contacts.
    """

    def __init__(self, env, *, gain_pos: float = 1.0, gain_yaw: float = 3.0, reach_after_s: float = 0.4,
                 close_after_s: float = 0.8, close_s: float = 0.5):
        import torch

        if env.config.mode != "sd":
            raise ValueError("the scripted agent drives the velocity-controlled base of SD mode; "
                             f"this env is in {env.config.mode!r} mode")
        self.env = env
        self.gain_pos = float(gain_pos)
        self.gain_yaw = float(gain_yaw)
        self._scale = torch.tensor(env.config.action.sd_scale, dtype=torch.float32, device=env.torch_device)
        self._actions = torch.zeros(env.num_envs, env.num_actions, device=env.torch_device)
        # the open start (reset.start='open'): reach from the standoff to the grasp with the gripper
        # open, close it after ``close_after_s``; the base waits for the contact
        self.open_start = bool(getattr(env, "open_start", False))
        self.reach_after = int(round(reach_after_s / env.dt))
        self.close_after = int(round(close_after_s / env.dt))
        self.close_steps = max(1, int(round(close_s / env.dt)))
        if self.open_start:
            r, dev = env.robot, env.torch_device
            cols = r.motor_action(env.config.mode)
            self._arm_cols = torch.tensor([cols[m] for m in r.arm_motors], dtype=torch.long, device=dev)
            self._arm_coords = torch.tensor([int(r.motor_coord[m]) for m in r.arm_motors], dtype=torch.long, device=dev)
            self._grip_col = cols[r.gripper_motor]
            self._arm_bias = torch.zeros(env.num_envs, len(r.arm_motors), device=dev)

    def _reach_and_close(self, a):
        """Open start: the arm servoed (the IK's angles plus an integral term that takes out the PD's
        sag under gravity, which would land the open jaw on the material's edge) to the standoff pose
        for ``reach_after`` steps, then onto the grasp; the gripper open until ``close_after``, then
        closing over ``close_steps``, from when the arm's target is the grasp's IK angles alone (the
        grasped start's zero arm action); the base waits for the contact."""
        import torch
        import warp as wp

        env = self.env
        length = env.episode_length_buf
        q_grasp, q_nominal = wp.to_torch(env.resets.q_grasp), wp.to_torch(env.resets.q_arm)
        goal = torch.where((length < self.reach_after)[:, None], q_nominal, q_grasp)
        q = wp.to_torch(env.state0.joint_q).view(env.num_envs, env.index.coord_count)[:, self._arm_coords]
        reaching = (length > 0) & (length < self.close_after)
        # closed on the material, the arm holds the grasp angles as it does after a grasped start
        self._arm_bias = torch.where(reaching[:, None], self._arm_bias + 0.5 * (goal - q), torch.zeros_like(q))
        reach = (goal + self._arm_bias - q_nominal) / self._scale[self._arm_cols]
        a[:, self._arm_cols] = reach.clamp(-1.0, 1.0)
        # close over ``close_steps``: a finger slammed shut from fully open knocks the object over
        closing = ((length - self.close_after).float() / self.close_steps).clamp(0.0, 1.0)
        a[:, self._grip_col] = 2.0 * closing - 1.0
        holding = wp.to_torch(env.gripper_contact).bool() & (length >= self.close_after)
        a[:, :6] *= holding[:, None].float()  # the base waits for the grasp

    def base_twist(self, robot: int = 0, frame: str | None = None):
        """The desired base twist (vx, vy, wz) of robot slot ``robot`` in its robot-plane frame,
        [num_envs, 3] torch; in ``frame`` 'object' (default: the env's ``ActionConfig.base_frame``) the
        object's desired twist in its plane frame instead, which the env turns into the base's: the
        same for every robot slot (with two robots the env moves both bases with that one twist)."""
        import torch
        import warp as wp

        env = self.env
        W, B = env.num_envs, env.index.body_count
        body_q = wp.to_torch(env.state0.body_q).view(W, B, 7)
        ob, rb = env.index.object.body, env.index.robots[robot].root_body
        p_o, q_o = body_q[:, ob, :3], body_q[:, ob, 3:]
        p_b, q_b = body_q[:, rb, :3], body_q[:, rb, 3:]
        ref = env.reference.frame
        ref_p = wp.to_torch(ref.obj_pos)
        ref_q = wp.to_torch(ref.obj_quat)
        ref_v = wp.to_torch(ref.obj_lin_vel)
        ref_w = wp.to_torch(ref.obj_ang_vel)
        psi_o, psi_b = _heading(q_o), _heading(q_b)
        e_xy = ref_p[:, :2] - p_o[:, :2]
        e_psi = _wrap(_heading(ref_q) - psi_o)
        v = ref_v[:, :2] + self.gain_pos * e_xy
        w = ref_w[:, 2] + self.gain_yaw * e_psi
        # worlds driven by a user command (env.set_command): its velocity, in the object-plane frame
        use = wp.to_torch(env.observation.use_command).bool()
        if bool(use.any()):
            cmd = wp.to_torch(env.observation.command)
            c, s = torch.cos(psi_o), torch.sin(psi_o)
            v_cmd = torch.stack([c * cmd[:, 0] - s * cmd[:, 1], s * cmd[:, 0] + c * cmd[:, 1]], dim=-1)
            v = torch.where(use[:, None], v_cmd, v)
            w = torch.where(use, cmd[:, 2], w)
        if (frame or self.env.config.action.base_frame) == "object":  # the env applies the lever arm
            c, s = torch.cos(psi_o), torch.sin(psi_o)
            return torch.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1], w], dim=-1)
        r = p_b[:, :2] - p_o[:, :2]
        vb = torch.stack([v[:, 0] - w * r[:, 1], v[:, 1] + w * r[:, 0]], dim=-1)
        c, s = torch.cos(psi_b), torch.sin(psi_b)
        local = torch.stack([c * vb[:, 0] + s * vb[:, 1], -s * vb[:, 0] + c * vb[:, 1], w], dim=-1)
        return local

    def __call__(self, obs):
        a = self._actions
        a.zero_()
        A = getattr(self.env, "robot_actions", self.env.num_actions)
        for k in range(getattr(self.env, "robot_count", 1)):  # two robots: each moves as if rigidly holding
            twist = self.base_twist(k)  # base_frame='object': the object's twist, the same for every robot
            a[:, k * A + 0] = twist[:, 0] / self._scale[0]
            a[:, k * A + 1] = twist[:, 1] / self._scale[1]
            a[:, k * A + 5] = twist[:, 2] / self._scale[5]
        if self.open_start:
            self._reach_and_close(a)
        return a


class TeleopAgent:
    """A teleoperation baseline for SD mode: the object's target velocity becomes the root's command.

    The paper's operator commands Spot's root linear and angular velocity (Teleop-Root) and, in
    Teleop-Root-Arm, also sets the arm's desired position to the initial contact pose. Here the
    operator is told the target velocity the policy sees (observation ``[0:3]``: vx, vy, yaw rate in
    the object-plane frame) and sends exactly that to the base, in the base's own frame: the robot
    starts facing along the object's x axis, so a straight command moves it as asked, but a turn
    spins the base about its own centre while the object ~1 m ahead swings around it (an operator
    commands the root, not the object; there is no lever-arm correction and no feedback on the
    object's pose, unlike :class:`ScriptedAgent`).

    The arm differs between the two baselines through ``compliance`` (beta in [0, 1)):

    - ``compliance = 0`` (Teleop-Root-Arm): the arm's target is the initial contact pose (zero arm
      action: the reset IK's grasp configuration), held with the servo's full stiffness.
    - ``compliance = beta > 0`` (Teleop-Root, beta = 0.9): passive compliance. After the arm has
      settled under the stiff servo for ``settle_steps`` (0.25 s), its pose q0 is the reference and
      the target becomes ``nominal + beta (q - q0)``: gravity stays compensated at q0 and the arm
      resists a deflection with (1 - beta) of the servo's stiffness (arm kp 500 -> 50 N m/rad), so
      it gives way to the object's pull instead of guiding it. The target stays within the action
      range (+-0.3 rad about the nominal pose).

    The gripper action is zero (the designed squeeze), as for the other scripted agents.
    """

    def __init__(self, env, *, compliance: float = 0.0, settle_steps: int = 5):
        import torch

        if env.config.mode != "sd":
            raise ValueError("the teleoperation baselines drive the velocity-controlled base of SD mode; "
                             f"this env is in {env.config.mode!r} mode")
        if not 0.0 <= compliance < 1.0:
            raise ValueError(f"compliance must be in [0, 1), got {compliance}")
        if env.config.action.base_frame != "robot":
            raise ValueError("the teleoperation baselines command the robot's root (ActionConfig.base_frame='robot'); "
                             f"this env's base columns command the held object (base_frame={env.config.action.base_frame!r})")
        self.env = env
        self.compliance = float(compliance)
        self.settle_steps = int(settle_steps)
        dev = env.torch_device
        self._scale = torch.tensor(env.config.action.sd_scale, dtype=torch.float32, device=dev)
        self._actions = torch.zeros(env.num_envs, env.num_actions, device=dev)
        # the arm's joint coordinates: motors [12:18] in the canonical order (legs, arm, gripper)
        self._arm = torch.tensor([int(c) for c in env.index.robot.motor_coord[12:18]], dtype=torch.long, device=dev)
        self._q0 = torch.zeros(env.num_envs, 6, device=dev)

    def _arm_q(self):
        """Each world's arm joint angles [num_envs, 6] (read from the env's current state)."""
        import warp as wp

        env = self.env
        return wp.to_torch(env.state0.joint_q).view(env.num_envs, env.index.coord_count)[:, self._arm]

    def __call__(self, obs):
        import torch

        target = obs["policy"][:, 0:3]
        a = self._actions
        a.zero_()
        a[:, 0] = target[:, 0] / self._scale[0]
        a[:, 1] = target[:, 1] / self._scale[1]
        a[:, 5] = target[:, 2] / self._scale[5]
        if self.compliance > 0.0:
            length = self.env.episode_length_buf
            q = self._arm_q()
            settled = length == self.settle_steps
            self._q0 = torch.where(settled[:, None], q, self._q0)
            offset = self.compliance * (q - self._q0) / self._scale[6:12]
            a[:, 6:12] = torch.where((length >= self.settle_steps)[:, None], offset, torch.zeros_like(offset))
        return a


def make_agent(name: str, env, *, seed: int = 0):
    """The scripted agent called ``name`` (one of :data:`AGENTS`) for ``env``.

    Raises:
        ValueError: an unknown name, or a one-robot agent (teleoperation) for a world of two robots.
    """
    if name in ("teleop_root", "teleop_root_arm") and getattr(env, "open_start", False):
        raise ValueError(f"the {name} agent starts from a made grasp (the paper's hardware protocol: the robot is "
                         "teleoperated to a stable grasp first); this env starts open (reset.start='open'): use "
                         "reset.start='grasped', or the scripted, zero or random agent")
    if name in ("teleop_root", "teleop_root_arm") and getattr(env, "robot_count", 1) > 1:
        raise ValueError(f"the {name} agent drives one robot; these worlds hold {env.robot_count} "
                         "(EnvConfig.chain=per_robot): use scripted, zero or random, or a trained checkpoint")
    if name == "zero":
        return ZeroAgent(env)
    if name == "scripted":
        return ScriptedAgent(env)
    if name == "feedforward":
        return ScriptedAgent(env, gain_pos=0.0, gain_yaw=0.0)
    if name == "random":
        return RandomAgent(env, seed=seed)
    if name == "teleop_root":
        return TeleopAgent(env, compliance=TELEOP_ROOT_COMPLIANCE)
    if name == "teleop_root_arm":
        return TeleopAgent(env, compliance=0.0)
    raise ValueError(f"unknown agent {name!r}; choose one of {', '.join(AGENTS)}")
