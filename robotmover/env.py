"""The vectorized environment: N worlds of a robot + object on Newton (MuJoCo-Warp), rsl-rl VecEnv.

``MoveEnv`` composes the stages of ``robotmover.kernels``, each a small container of its own
buffers beside its kernels, in the order of the paper's step (:meth:`MoveEnv._device_step`):

    act (actions -> PD targets / base twist) -> substeps (kinematic base, MuJoCo-Warp)
    -> contact -> chain (+ the reference at the new frame) -> reward -> terminations, NaN guard,
    episode statistics -> resets of finished worlds -> observations

On GPU that sequence is captured in a CUDA graph (eager on CPU). Every size comes from the
robot's layout (``robotmover.scenes.robot.RobotLayout``: motors, action columns, keypoints) and
the reference bank. Torch sees the Warp buffers through ``wp.to_torch`` views made once
(zero-copy); a step copies the actions in, replays the graph and returns the same views. Nothing
is read back to the host inside a step: counters (NaN resets, overflows, IK residuals) stay on
the device and are read by :meth:`MoveEnv.diagnostics` when the caller asks.
"""

from __future__ import annotations

import contextlib
from dataclasses import asdict

import numpy as np

from robotmover.config import EnvConfig
from robotmover.errors import ConfigError
from robotmover.geometry import quat_rotate
from robotmover.runtime import init_warp

__all__ = ["MoveEnv"]


class MoveEnv:
    """RobotMover's environment, an rsl-rl ``VecEnv`` (duck-typed and registered as one).

    Attributes (rsl-rl contract): ``num_envs``, ``num_actions``, ``max_episode_length``,
    ``episode_length_buf`` (a torch view), ``device``, ``cfg`` (a dict of the EnvConfig).
    Stages: ``physics``, ``act``, ``contact``, ``chain``, ``reference``, ``rewards``, ``episode``,
    ``resets``, ``observation`` (``robotmover.kernels``). Per-robot buffers (contact, chain) have a
    robot axis. A world holds one robot, or two with ``EnvConfig.chain='per_robot'`` (the paper's
    multi-robot collaboration): then the per-robot stages are one per robot (``acts``, ``references``,
    ``rewards.stages``, ``observations``), the policy's observation and action are the two robots'
    concatenated, the reward is the sum of the robots' rewards and an episode ends when either robot
    falls or drops its grip, or the object tips (docs/two-arm.md).
    """

    def __init__(self, cfg: EnvConfig | None = None, *, bank=None):
        from robotmover.scenes.objects import get_object
        from robotmover.scenes.robot import get_robot

        self.config = cfg = cfg or EnvConfig()
        self.cfg = asdict(cfg)
        self.wp_device = self.device = init_warp(cfg.device)
        self.is_cuda = self.wp_device.startswith("cuda")
        self.num_envs = cfg.num_envs
        self.dt = cfg.control_dt
        self.max_episode_length = int(round(cfg.termination.episode_length_s / cfg.control_dt))
        self.object_spec = get_object(cfg.object)
        self.robot_spec = get_robot(cfg.robot)
        self.robot_count = R = cfg.robot_count
        bank = bank if bank is not None else self._load_bank(cfg)
        bank.validate()
        # clips of another category's object (the cart on chair clips): hold this object where the
        # demonstrator held that one (a bank of the object's own category comes back unchanged)
        from robotmover.demos.processing import regrasp_bank, regrasp_clips

        spec = self.object_spec
        self.regrasped_clips = regrasp_clips(bank, spec.name, spec.category)
        bank = regrasp_bank(bank, spec.name, spec.category, spec.grasp.pos)
        self.bank = self._chain_bank(bank, cfg.chain)
        self.clip_count = len(self.bank.clip_start)
        self.clip_pool_ids = self._clip_pool(cfg)
        self.clip_curriculum = None  # reset.clip_curriculum > 0: the pool follows the clips' training scores
        if cfg.reset.clip_curriculum > 0:
            from robotmover.curriculum import ClipCurriculum

            self.clip_curriculum = ClipCurriculum(self.clip_pool_ids, self.clip_count, cfg.reset.clip_curriculum,
                                                  self.wp_device)
            self.clip_pool_ids = self.clip_curriculum.pool
        if R > 1:
            self._two_grasps()  # fails early for an object too small for two grasps
        self.open_start = cfg.reset.start == "open"
        if self.open_start and R > 1:
            raise ValueError("reset.start='open' (the paper's blind-contact start) is built for one robot per world; "
                             f"this env has robot_count={R}: use reset.start='grasped'")
        self.min_frames = max(2, int(round(cfg.reset.min_episode_s / cfg.control_dt)))
        if int(self.bank.clip_length[self.clip_pool_ids].max()) <= self.min_frames:
            raise ValueError(f"reference clips are at most {int(self.bank.clip_length.max())} frames; episodes need "
                             f"{self.min_frames} (reset.min_episode_s = {cfg.reset.min_episode_s} s)")
        self._build_worlds()
        self._build_stages()
        self._torch_views()
        self.episode.ep.reset.fill_(True)  # first reset of every world
        self._reset_and_observe()
        if self.is_cuda and cfg.cuda_graph:
            self._capture()

    # ------------------------------------------------------------------ construction
    def _clip_pool(self, cfg: EnvConfig) -> np.ndarray:
        """The clips episodes start from: the ``cfg.clips`` split, each clip of a kind that
        ``reset.clip_repeat`` names repeated that many times (the reset draws uniformly from the pool)."""
        pool = self.bank.split(cfg.clips)
        repeat = cfg.reset.clip_repeats()
        if not repeat:
            return pool
        from robotmover.demos.kinds import bank_kinds

        kinds = bank_kinds(self.bank)
        have = sorted({kinds[c] for c in pool})
        missing = [k for k in repeat if k not in have]
        if missing:
            raise ConfigError(f"reset.clip_repeat: the clips of the '{cfg.clips}' split have no {', '.join(missing)} "
                              f"clip (their kinds: {', '.join(have)})")
        return np.repeat(pool, [repeat.get(kinds[c], 1) for c in pool])

    @staticmethod
    def _load_bank(cfg: EnvConfig):
        from robotmover.demos import default_reference_bank, demo_file_of, load_reference_bank
        from robotmover.scenes.objects import get_object

        category = cfg.demo_category or get_object(cfg.object).category
        if category == "cart":
            category = "chair"  # the paper moves the cart with the chair policy
        if cfg.demos is None:
            return default_reference_bank(category, seed=0)
        bank = load_reference_bank(demo_file_of(cfg.demos))
        if bank.category != category:
            raise ValueError(
                f"{cfg.demos} holds {bank.category} demonstrations, but {cfg.object!r} trains on {category} ones; "
                f"set env.demo_category={bank.category} (--set) to train on them anyway")
        return bank

    @staticmethod
    def _chain_bank(bank, chain: str):
        """The bank with the chain ``EnvConfig.chain`` asks for (two-arm sets only, but 'bank')."""
        if chain in ("aggregate", "left", "right"):
            return bank.with_chain(chain)
        if chain == "per_robot":
            bank.require_two_arm(what="two-robot training (--chain per-robot)")
        return bank

    def _two_grasps(self) -> tuple[float, float]:
        """(y_min, y_max): how far from the middle of the object's grasped edge two robots' grasps may
        sit (object y) [m]; refuses an object whose edge cannot hold two grasps ``grasp_spacing`` apart."""
        rc, o = self.config.reset, self.object_spec
        _, hi = o.extents()
        y_min, y_max = 0.5 * rc.grasp_spacing, float(hi[1]) - rc.grasp_margin
        if y_max < y_min:
            raise ValueError(f"two robots need two grasps {rc.grasp_spacing} m apart on the {o.name}'s grasped edge, "
                             f"but it spans only {2 * float(hi[1]):.2f} m (with {rc.grasp_margin} m margins); "
                             "choose a larger object (coffee_table) or one robot")
        return y_min, y_max

    def _build_worlds(self):
        """The worlds (robot layout, object), the physics stage and the per-world state view."""
        from robotmover.kernels.physics import Physics
        from robotmover.kernels.state import world_state
        from robotmover.scenes.builder import WorldSpec, build_worlds

        cfg = self.config
        if cfg.action.base_frame == "object" and cfg.mode != "sd":  # before the build: fail at once
            raise ValueError("ActionConfig.base_frame='object' turns SD's base columns into the held object's twist; "
                             f"this env is in {cfg.mode!r} mode (no base columns): use base_frame='robot'")
        if cfg.action.base_frame == "object" and self.robot_count > 1 and (cfg.action.base_accel > 0
                                                                           or cfg.action.base_ang_accel > 0):
            # each base's ramp would clip its own twist change, and the bases would stop moving as one rigid
            # motion of the object, the point of the object frame with several robots (docs/design.md)
            raise ValueError(f"ActionConfig.base_accel / base_ang_accel ({cfg.action.base_accel}, "
                             f"{cfg.action.base_ang_accel}) with base_frame='object' and robot_count="
                             f"{self.robot_count}: each base would ramp on its own and bend the one rigid motion "
                             "of the object that all bases follow; use base_frame='robot' or no acceleration limit")
        self.worlds = build_worlds(self.num_envs, WorldSpec(
            object=self.object_spec, robot=self.robot_spec, kinematic_base=(cfg.mode == "sd"),
            legs_touch_ground=cfg.legs_touch_ground, weld_legs=cfg.welds_legs, robot_count=self.robot_count),
            device=self.wp_device)
        self.model, self.index = self.worlds.model, self.worlds.index
        self.robots = self.index.robots
        self.robot = self.robots[0]
        self.robot_actions = len(self.robot.action_names(cfg.mode))
        self.num_actions = self.robot_count * self.robot_actions  # robot 0's columns, then robot 1's
        scale = cfg.action.scale(cfg.mode)
        if len(scale) != self.robot_actions:
            raise ValueError(f"ActionConfig.{cfg.mode}_scale has {len(scale)} values; robot {self.robot_spec.name} "
                             f"takes {self.num_actions} {cfg.mode.upper()} actions "
                             f"({', '.join(self.robot.action_names(cfg.mode))})")
        self.physics = Physics(self.model, cfg.solver, self.num_envs, cfg.control_dt, self.wp_device)
        self.substeps, self.sim_dt = self.physics.substeps, self.physics.sim_dt
        # Physics.launch leaves state0 the same object after every step, so one view serves all stages.
        self.world_views = [world_state(self.model, self.physics.state0, self.index, robot=r)
                            for r in range(self.robot_count)]
        self.world = self.world_views[0]

    def _build_stages(self):
        from robotmover.kernels.contact import Contact
        from robotmover.kernels.episode import Episode
        from robotmover.kernels.reference import Reference
        from robotmover.kernels.reward import TERMS, RobotStep

        import warp as wp

        W, R, dev, cfg = self.num_envs, self.robot_count, self.wp_device, self.config
        self.term_names = TERMS
        # base_frame='object': every robot's base command in one [world, robot] buffer, the object's
        # twist turned into each base's there (with two robots, one rigid motion of the object)
        self.object_frame = None
        if cfg.action.base_frame == "object":
            from robotmover.kernels.action import ObjectFrameBases

            self.object_frame = ObjectFrameBases(W, base_body=[r.root_body for r in self.robots],
                                                 hand_body=[r.gripper_body for r in self.robots],
                                                 object_body=self.index.object.body,
                                                 body_count=self.index.body_count, device=dev)
        self.acts = [self._make_actions(r) for r in range(R)]
        self.act = self.acts[0]
        self.contact = Contact(W, len(self.index.robots), len(self.robot.bodies), len(self.robot.foot_shapes),
                               self._contact_shapes(), cfg.reward.force_min, dev)
        self.chain = self._make_chain()
        # robot r imitates arm r (0 left, 1 right) of a two-arm clip; one robot imitates the bank's chain
        banks = [self.bank] if R == 1 else [self.bank.with_chain(arm) for arm in ("left", "right")]
        self.references = [Reference(W, b, dev) for b in banks]
        self.reference = self.references[0]  # the object's reference (the same in every robot's)
        self.episode = Episode(W, len(TERMS), self.reference.bank.clip_length, self._termination_params(), self.dt,
                               dev, robot_roots=None if R == 1 else [r.root_body for r in self.robots])
        if self.clip_curriculum is not None:
            self.episode.tally = (self.clip_curriculum.score_sum, self.clip_curriculum.episode_count)
        self.resets = self._make_resets()
        # each robot's per-world views: what the per-robot stages (reward, observation) read
        c, r = self.chain.chains, self.contact
        self._robot_steps = []
        for k in range(R):
            step = RobotStep()
            step.keypoints, step.dirs = c.keypoints[:, k], c.dirs[:, k]
            step.node_count, step.gripper_force = c.node_count[:, k], r.sums.gripper_force[:, k]
            self._robot_steps.append(step)
        self._robot0 = self._robot_steps[0]
        self.robot_gripper_contact = [r.result.gripper_contact[:, k] for k in range(R)]
        if R == 1:
            self.rewards = self._make_rewards(0)
            self.gripper_contact = self.robot_gripper_contact[0]
            self._collision_force = r.sums.collision_force[:, 0]
        else:
            from robotmover.kernels.reward import RobotRewards

            self.rewards = RobotRewards(W, [self._make_rewards(k) for k in range(R)], dev)
            self.gripper_contact = wp.zeros(W, dtype=wp.int32, device=dev)  # every robot holds
            self._collision_force = wp.zeros(W, dtype=float, device=dev)  # the largest robot's
        self._make_observations()

    def _make_actions(self, slot: int = 0):
        from robotmover.kernels.action import Actions, KinematicBase

        cfg, r, m = self.config, self.robots[slot], self.model
        base = None
        if cfg.mode == "sd":
            base = KinematicBase()
            base.root_coord, base.root_dof = r.root_coord, r.root_dof
            base.coord_count, base.dof_count = self.index.coord_count, self.index.dof_count
            base.root_com = self._vec3(m.body_com.numpy()[r.root_body])
            base.height_min, base.height_max = self.robot_spec.base_height_range
        dofs = np.asarray(r.motor_dof)
        home = np.asarray(r.home, dtype=np.float32)  # a welded motor (dof -1) is held at home
        lower = np.where(dofs >= 0, m.joint_limit_lower.numpy()[np.maximum(dofs, 0)], home)
        upper = np.where(dofs >= 0, m.joint_limit_upper.numpy()[np.maximum(dofs, 0)], home)
        shared = None if self.object_frame is None else self.object_frame.robot_command(slot)
        return Actions(self.num_envs, motor_action=r.motor_action(cfg.mode), motor_coord=r.motor_coord,
                       lower=lower, upper=upper,
                       scale=self.action_scale(slot), clip=cfg.action.clip, coord_count=self.index.coord_count,
                       base=base, accel=(cfg.action.base_accel, cfg.action.base_ang_accel), device=self.wp_device,
                       base_command=shared)

    def action_scale(self, slot: int = 0) -> tuple[float, ...]:
        """Each action column's scale as the env applies it: ``ActionConfig``'s, except the open start's
        gripper column, which spans the finger from open (-1) to the holding squeeze (+1) around the
        half-closed zero action (signed: ``target = nominal + scale * a``)."""
        cfg, r = self.config, self.robots[slot]
        scale = list(cfg.action.scale(cfg.mode))
        if self.open_start:
            scale[r.motor_action(cfg.mode)[r.gripper_motor]] = 0.5 * (self._finger_hold() - self.robot_spec.gripper_open)
        return tuple(scale)

    def _finger_hold(self) -> float:
        """The finger's servo target while holding: the grip torque's squeeze beyond the material [rad]."""
        return self.index.grip.hold_target(self.robot_spec.grip_torque, self.robot_spec.gripper_closed)

    def _contact_shapes(self):
        from robotmover.kernels.contact import ContactShapes

        ix, m = self.index, self.model
        s = ContactShapes()
        s.body, s.world = m.shape_body, m.shape_world
        s.role, s.robot, s.robot_body = self._i32(ix.shape_role), self._i32(ix.shape_robot), self._i32(ix.shape_robot_body)
        s.gripper, s.foot = self._i32(ix.shape_gripper), self._i32(ix.shape_foot)
        return s

    def _make_chain(self):
        from robotmover.kernels.chain import Chain

        robots = self.index.robots
        return Chain(self.num_envs, [r.keypoint_body for r in robots], [r.keypoint_offset for r in robots],
                     self.robot.body_path_keypoints, self.wp_device)

    def _make_rewards(self, slot: int = 0):
        import warp as wp

        from robotmover.kernels.reward import TERMS, Reward, RewardParams, RewardTables

        c, r = self.config.reward, self.robots[slot]
        t = RewardTables()
        t.chain_weights = wp.array(np.asarray(c.chain_weights, dtype=np.float32), dtype=float, device=self.wp_device)
        t.gripper_kp = r.keypoint("gripper")
        t.ig_robot_kp, t.foot_kp = self._i32(r.ig_keypoints), self._i32(r.foot_keypoints)
        _, hi = self.object_spec.extents()
        t.object_kp_offset = wp.array(np.array([[0.0, 0.0, 0.0], list(self.object_spec.grasp.pos), [0.0, 0.0, hi[2]]],
                                               dtype=np.float32), dtype=wp.vec3, device=self.wp_device)
        t.motor_dof = self._i32(r.motor_dof)
        p = RewardParams()
        p.w_pos, p.w_heading, p.w_vel, p.w_yaw_rate = c.w_pos, c.w_heading, c.w_vel, c.w_yaw_rate
        p.w_ee, p.w_ik, p.w_ig = c.w_ee, c.w_ik, c.w_ig
        p.force_min = c.force_min
        p.base_height_target = self.robot_spec.stand_height
        p.robot_ig_scale = c.robot_ig_scale if c.robot_ig_scale is not None else self._robot_ig_scale()
        p.gate_baselines = int(c.gate_baselines)
        weights = c.term_weights()
        return Reward(self.num_envs, [weights[k] for k in TERMS], t, p, self.wp_device)

    def _robot_ig_scale(self) -> float:
        """The robot's body scale for RL-IG: its gripper -> wrist -> elbow -> shoulder -> base path length."""
        r = self.robot
        body_q0 = self.model.body_q.numpy()
        kp_home = np.array([quat_rotate(body_q0[b][3:7], o) + body_q0[b][:3]
                            for b, o in zip(r.keypoint_body, r.keypoint_offset, strict=True)])
        path = [r.keypoint(k) for k in ("gripper", "wrist", "elbow", "shoulder", "base")]
        return float(sum(np.linalg.norm(kp_home[a] - kp_home[b]) for a, b in zip(path, path[1:])))

    @property
    def _episode_start(self) -> tuple[int, int]:
        """(no-contact counter, contact flag) a reset world starts with. Grasped start: (0, 1), the
        gripper holds from the first step. Open start: no contact yet, and the counter starts
        ``grasp_time - drop_time`` below zero, so an episode that never touches the object ends as
        dropped after ``grasp_time``, and one that has held ends ``drop_time`` after it let go."""
        if not self.open_start:
            return 0, 1
        t = self.config.termination
        return int(round(t.drop_time / self.dt)) - int(round(t.grasp_time / self.dt)), 0

    def _termination_params(self):
        from robotmover.kernels.episode import TerminationParams

        t = self.config.termination
        p = TerminationParams()
        p.max_episode_length, p.drop_steps = self.max_episode_length, int(round(t.drop_time / self.dt))
        p.end_on_collision, p.collision_force_max = int(t.collision), t.collision_force
        p.base_height_min = t.base_height_min if self.config.mode == "fd" else -1.0
        p.base_tilt_max, p.object_tilt_max = t.base_tilt_max, t.object_tilt_max
        return p

    def _make_resets(self):
        import warp as wp

        from robotmover.kernels.reset import PlaceParams, Reset, ResetRobots, RobotPlaceParams

        rc, g = self.config.reset, self.object_spec.grasp
        arm, ik = self._arm_chain(), self._ik_params(rc.ik_iterations)
        reach = rc.reach if rc.reach is not None else self.robot_spec.reach
        place = PlaceParams()
        place.grasp_pos, place.shoulder_xy, place.reach = self._vec3(g.pos), arm.shoulder, reach
        place.grasp_quat = wp.quat(*g.quat)
        place.aim_along_grasp = self._i32(self.regrasped_clips.astype(np.int32))
        place.pos_noise, place.yaw_noise, place.height_noise = rc.pos_noise, rc.yaw_noise, rc.height_noise
        place.stand_height = self.robot_spec.stand_height
        common = dict(seed=int(self.config.seed), clip_pool=self.clip_pool_ids, min_frames=self.min_frames,
                      place=place, arm=arm, ik=ik, ik_start=self._nominal_arm(arm, reach), draw=self._object_draw(),
                      device=self.wp_device)
        if self.robot_count == 1:
            ik_grasp = self._ik_params(rc.ik_iterations, on_grasp=True) if self.open_start else None
            return Reset(self.num_envs, pose=self._reset_pose(), ik_grasp=ik_grasp, **common)
        y_min, y_max = self._two_grasps()
        robot_place = []
        for slot in range(self.robot_count):
            rp = RobotPlaceParams()
            rp.grasp_pos, rp.grasp_jaw, rp.shoulder_xy, rp.reach = place.grasp_pos, ik.grasp_jaw, arm.shoulder, reach
            rp.side = 1.0 if slot == 0 else -1.0  # robot 0 takes the left hand's (+y) half of the edge
            rp.y_min, rp.y_max, rp.splay = y_min, y_max, rc.splay
            robot_place.append(rp)
        return ResetRobots(self.num_envs, poses=[self._reset_pose(k) for k in range(self.robot_count)],
                           robot_place=robot_place, hand_pos=[ref.bank.hand_pos for ref in self.references], **common)

    def _arm_chain(self):
        """The arm's joints as the reset IK's serial chain off the base."""
        import warp as wp

        from robotmover.kernels.reset import ArmChain

        m, r, dev = self.model, self.robot, self.wp_device
        joints = [r.motor_joint[k] for k in r.arm_motors]
        parent, child = m.joint_parent.numpy(), m.joint_child.numpy()
        if parent[joints[0]] != r.root_body or any(parent[j] != child[i] for i, j in zip(joints, joints[1:])):
            raise ValueError(f"the reset IK needs the arm joints {', '.join(self.robot_spec.arm_joints)} to be a "
                             "serial chain off the base")
        dofs = [r.motor_dof[k] for k in r.arm_motors]
        a = ArmChain()
        a.base_x_offset = wp.transform_identity()
        a.joint_X_p = wp.array(m.joint_X_p.numpy()[joints], dtype=wp.transform, device=dev)
        a.joint_X_c = wp.array(m.joint_X_c.numpy()[joints], dtype=wp.transform, device=dev)
        a.joint_axis = wp.array(m.joint_axis.numpy()[dofs], dtype=wp.vec3, device=dev)
        a.lower = wp.array(m.joint_limit_lower.numpy()[dofs], dtype=float, device=dev)
        a.upper = wp.array(m.joint_limit_upper.numpy()[dofs], dtype=float, device=dev)
        body_q0 = m.body_q.numpy()  # base frame: the base starts unrotated
        a.shoulder = self._vec3(body_q0[r.keypoint_body[r.keypoint("shoulder")]][:3] - body_q0[r.root_body][:3])
        a.tool = self._vec3(r.gripper_offset)
        return a

    def _ik_params(self, iterations: int, *, on_grasp: bool | None = None):
        """The reset IK's target: the jaw point on the grasp, or (``on_grasp`` False; default: the open
        start) ``reset.standoff`` back from it along the grasp's approach and ``reset.clearance`` off
        the material."""
        import warp as wp

        from robotmover.kernels.reset import IkParams

        on_grasp = not self.open_start if on_grasp is None else on_grasp
        rc = self.config.reset
        standoff, clearance = (0.0, 0.0) if on_grasp else (rc.standoff, rc.clearance)
        g = self.object_spec.grasp
        z = quat_rotate(g.quat, [0.0, 0.0, 1.0])
        x = quat_rotate(g.quat, [1.0, 0.0, 0.0])
        p = IkParams()
        p.grasp_jaw = self._vec3(np.asarray(g.pos) - (0.5 * g.thickness + clearance) * z - standoff * x)
        p.grasp_quat = wp.quat(*g.quat)
        p.iterations, p.rot_weight, p.damping = int(iterations), 0.3, 1.0e-3
        return p

    def _nominal_arm(self, arm, reach: float) -> np.ndarray:
        """The arm's grasp for the nominal placement (object straight ahead at ``reach``), solved once;
        every reset iterates from it."""
        from robotmover.kernels.reset import nominal_grasp

        grasp = np.asarray(self.object_spec.grasp.pos)
        obj_pos = np.array([arm.shoulder[0] + reach - grasp[0], -grasp[1], 0.0], dtype=np.float32)
        q, err = nominal_grasp(arm, self._ik_params(60), first_guess=self.robot_spec.ik_seed,
                               base_height=self.robot_spec.stand_height, object_pos=obj_pos, device=self.wp_device)
        if err > 0.01:
            rc = self.config.reset
            where = (f"start {rc.standoff} m short of the {self.object_spec.name}'s grasp and {rc.clearance} m off it"
                     if self.open_start else f"reach the {self.object_spec.name}'s grasp")
            raise ValueError(f"the arm cannot {where} at reach {reach} m (best IK error {err:.3f} m); change reset.reach"
                             + (", reset.standoff or reset.clearance" if self.open_start else ""))
        return q

    def _reset_pose(self, slot: int = 0):
        import warp as wp

        from robotmover.kernels.reset import ResetPose

        r, ix, grip = self.robots[slot], self.index, self.index.grip
        p = ResetPose()
        p.coord_count, p.dof_count, p.root_coord, p.object_coord = ix.coord_count, ix.dof_count, r.root_coord, \
            ix.object.coord
        p.motor_coord, p.arm_motor, p.gripper_motor = self._i32(r.motor_coord), self._i32(r.arm_motors), r.gripper_motor
        p.home = wp.array(np.asarray(r.home, dtype=np.float32), dtype=float, device=self.wp_device)
        hold = self._finger_hold()
        if self.open_start:  # open, the zero action half-closed (the gripper column spans open..hold)
            p.finger_start, p.finger_nominal = self.robot_spec.gripper_open, 0.5 * (self.robot_spec.gripper_open + hold)
        else:  # on the material, servo target a squeeze beyond
            p.finger_start, p.finger_nominal = grip.contact_angle, hold
        p.default_q = wp.array(self.model.joint_q.numpy()[: ix.coord_count], dtype=float, device=self.wp_device)
        return p

    def _object_draw(self):
        """The object's randomization: its own shapes (wheels keep their friction), nominal mass and inertia."""
        import warp as wp

        from robotmover.kernels.reset import ObjectDraw

        ix, m, rc = self.index, self.model, self.config.reset
        shape_body = m.shape_body.numpy()
        own = [s for s in ix.object.shapes if shape_body[s] == ix.object.body]
        if own != list(range(own[0], own[-1] + 1)):
            raise ValueError("the object's body shapes must be contiguous")
        d = ObjectDraw()
        d.body_count, d.shape_count, d.object_body = ix.body_count, ix.shape_count, ix.object.body
        d.shape_first, d.shape_end = own[0], own[-1] + 1
        d.nominal_mass = float(m.body_mass.numpy()[ix.object.body])
        d.nominal_inertia = wp.mat33(*m.body_inertia.numpy()[ix.object.body].ravel())
        d.mass_scale_lo, d.mass_scale_hi = rc.mass_scale
        d.friction_lo, d.friction_hi = (max(0.06, self.object_spec.friction * s) for s in rc.friction_scale)
        return d

    def _make_observation(self, slot: int = 0):
        import warp as wp

        from robotmover.kernels.obs import Observation, ObservationLayout

        r, s = self.robots[slot], self.robot_spec
        layout = ObservationLayout()
        layout.joint_coord = self._i32([r.motor_coord[k] for k in r.observed_motors])
        layout.joint_dof = self._i32([r.motor_dof[k] for k in r.observed_motors])
        layout.joint_welded_q = wp.array(np.asarray([r.home[k] for k in r.observed_motors], dtype=np.float32),
                                         dtype=float, device=self.wp_device)
        layout.gripper_coord = r.motor_coord[r.gripper_motor]
        layout.gripper_closed, layout.gripper_open = s.gripper_closed, s.gripper_open
        segments = self.references[slot].bank.chain_dirs.shape[1] if self.config.critic_chain else 0
        return Observation(self.num_envs, layout, self.wp_device, chain_segments=segments)

    def _make_observations(self):
        """One observation stage per robot; with two robots each writes its block of columns of the
        shared policy / critic buffers (robot 0's columns first), so the rows torch reads are the
        robots' observations concatenated."""
        import warp as wp

        self.observations = [self._make_observation(k) for k in range(self.robot_count)]
        self.observation = self.observations[0]
        if self.robot_count == 1:
            self._policy_bufs, self._critic_bufs = self.observation.policy, self.observation.critic
            return
        W, R = self.num_envs, self.robot_count
        P, C = self.observation.policy[0].shape[1], self.observation.critic[0].shape[1]
        self._policy_bufs = [wp.zeros((W, R * P), dtype=float, device=self.wp_device) for _ in (0, 1)]
        self._critic_bufs = [wp.zeros((W, R * C), dtype=float, device=self.wp_device) for _ in (0, 1)]
        for k, o in enumerate(self.observations):
            o.policy = [b[:, k * P:(k + 1) * P] for b in self._policy_bufs]
            o.critic = [b[:, k * C:(k + 1) * C] for b in self._critic_bufs]

    def _i32(self, values):
        import warp as wp

        return wp.array(np.asarray(values, dtype=np.int32), dtype=wp.int32, device=self.wp_device)

    @staticmethod
    def _vec3(values):
        import warp as wp

        return wp.vec3(*[float(v) for v in values])

    def _torch_views(self):
        import torch
        import warp as wp
        from tensordict import TensorDict

        t, W = wp.to_torch, self.num_envs
        self.torch_device = torch.device(self.wp_device)
        ep, stats = self.episode.ep, self.episode.stats
        self._t_actions, self._t_reward = t(self.act.actions), t(self.rewards.reward)
        self._t_robot_actions = [t(a.actions) for a in self.acts]
        self._t_done, self._t_time_out = t(ep.done), t(ep.time_out)
        self.episode_length_buf = t(ep.length)
        self._t_last = {k: t(getattr(stats, k)) for k in ("sums", "track", "track_alive", "length", "contact_lost")}
        o = self.observation
        self._obs = [TensorDict({"policy": t(self._policy_bufs[k]), "critic": t(self._critic_bufs[k])}, batch_size=[W],
                                device=self.torch_device) for k in (0, 1)]
        self._cur = 0
        self._extras = {"time_outs": self._t_time_out, "log": {}}
        self._graphs = None
        self._stream = wp.get_stream(self.wp_device) if self.is_cuda else None
        self._torch_stream = wp.stream_to_torch(self._stream) if self.is_cuda else None

    # ------------------------------------------------------------------ the device step
    def _device_step(self, into: int):
        """One control step of every world, in the paper's order (one CUDA graph on GPU)."""
        self._simulate()  # act -> substeps
        self._sense()  # contact -> chain, the reference at the new frame
        self._score()  # reward -> terminations, episode statistics
        self._reset_masked()  # resets of the worlds that ended
        self._observe(into)  # observations
        for a in self.acts:
            a.remember()

    def _simulate(self):
        """Actions to PD targets (and SD's base command), then the physics substeps."""
        for a in self.acts:
            a.launch(self.physics.control.joint_target_q)
        if self.object_frame is not None:
            self.object_frame.launch(self.world.body_q, self.episode.ep.length)
        move_base = None
        if self.config.mode == "sd":
            move_base = self.act.move_base if self.robot_count == 1 else self._move_bases
        self.physics.launch(move_base)

    def _move_bases(self, joint_q, joint_qd, dt: float):
        for a in self.acts:
            a.move_base(joint_q, joint_qd, dt)

    def _sense(self):
        """One frame further into the clips; contacts, chains, the reference at the new frame."""
        p = self.physics
        self.episode.advance()
        self.contact.launch(p.contacts, p.contact_force, self.world.body_q)
        self.chain.launch(self.world, self.contact.result)
        for ref in self.references:
            ref.launch(self.episode.ep.clip, self.episode.ep.frame, self.resets.placement.align)

    def _score(self):
        """Rewards, then terminations (and the NaN guard) and the finished episodes' statistics."""
        a, r = self.act, self.rewards
        if self.robot_count == 1:
            r.launch(self.world, self.reference.frame, self._robot0, self.physics.joint_torque, a.actions,
                     a.prev_actions)
        else:
            r.launch(self.world_views, [ref.frame for ref in self.references], self._robot_steps,
                     self.physics.joint_torque, self.acts)
            self._combine_contact()
        self.episode.launch(self.world, self.gripper_contact, self._collision_force, r.reward, r.episode_sums,
                            r.track_sum)

    def _combine_contact(self):
        """Two robots: the world's contact as its terminations read it (every robot holds, largest collision)."""
        import warp as wp

        from robotmover.kernels.contact import combine_robots

        wp.launch(combine_robots, dim=self.num_envs, device=self.wp_device, inputs=[
            self.contact.result.gripper_contact, self.contact.sums.collision_force],
            outputs=[self.gripper_contact, self._collision_force])

    def _reset_masked(self, sample: bool = True):
        """Reset the worlds in the episode stage's reset mask (device-side; capturable). ``sample=False``
        keeps the clip and start frame already set."""
        import warp as wp

        from robotmover.kernels.episode import clear_masked

        ep, p = self.episode.ep, self.physics
        nominal = self.act.nominal if self.robot_count == 1 else [a.nominal for a in self.acts]
        self.resets.launch(ep.reset, ep, self.reference.bank, self.model, p.state0, p.control, nominal,
                           sample=sample)
        p.reset(ep.reset, exact_mass=self.config.reset.mass_constants == "exact")
        start = self._episode_start
        if self.robot_count == 1:
            wp.launch(clear_masked, dim=self.num_envs, device=self.wp_device, inputs=[ep.reset, *start], outputs=[
                ep, self.rewards.track_sum, self.rewards.episode_sums, self.act.prev_actions, self.act.actions,
                self.gripper_contact, self.act.base_twist])
            return
        for k, (a, stage) in enumerate(zip(self.acts, self.rewards.stages, strict=True)):
            wp.launch(clear_masked, dim=self.num_envs, device=self.wp_device, inputs=[ep.reset, *start], outputs=[
                ep, stage.track_sum, stage.episode_sums, a.prev_actions, a.actions, self.robot_gripper_contact[k],
                a.base_twist])
        self._combine_contact()

    def _observe(self, into: int):
        """Observations into buffer set ``into`` (0 or 1), from the reference at each world's frame."""
        for ref in self.references:  # (two robots: each robot's chain; the object's is the same in each)
            ref.launch(self.episode.ep.clip, self.episode.ep.frame, self.resets.placement.align)
        if self.robot_count == 1:
            self.observation.launch(self.world, self.reference.frame, self.gripper_contact, into)
            return
        for k, o in enumerate(self.observations):  # the object's reference is every robot's; the chain robot k's
            o.launch(self.world_views[k], self.references[k].frame, self.robot_gripper_contact[k], into)

    def _capture(self):
        """One graph per observation buffer set; step() alternates them."""
        import warp as wp

        graphs = []
        with wp.ScopedStream(self._stream):
            self._device_step(1)  # warm-up: compiles kernels, lets the solver allocate lazily
            for into in (0, 1):
                with wp.ScopedCapture(device=self.wp_device, stream=self._stream) as capture:
                    self._device_step(into)
                graphs.append(capture.graph)
        self._graphs = graphs
        # The warm-up stepped the worlds and drew resets: rewind the random streams to where they
        # were before the first reset and start the same episodes an eager env starts with, and
        # forget what the warm-up counted.
        self.resets.rng_counter.zero_()
        for a in (self.episode.nan_count, self.episode.reason_count):
            a.zero_()
        if self.clip_curriculum is not None:
            self.clip_curriculum.score_sum.zero_()
            self.clip_curriculum.episode_count.zero_()
        self.physics.clear_counters()
        self.clear_episode_stats()
        self.reset()

    # ------------------------------------------------------------------ VecEnv API
    @property
    def _graph(self):
        return None if self._graphs is None else self._graphs[0]

    def get_observations(self):
        """TensorDict with ``policy`` [num_envs, policy_dim] and ``critic`` [num_envs, critic_dim] (views;
        47 and 61 for Spot, see ``robotmover.kernels.obs``).

        Two buffer sets alternate: what a step returns stays valid until the step after next."""
        return self._obs[self._cur]

    def step(self, actions):
        """Advance every world one control step (:meth:`_device_step`, replayed as a graph on GPU).

        Args:
            actions: [num_envs, num_actions] torch tensor on this env's device.

        Returns:
            (observations, rewards [num_envs], dones [num_envs], extras) where extras holds
            ``time_outs`` [num_envs] and ``log``, a dict of per-term means (device scalars).
        """
        import torch
        import warp as wp

        if actions.shape != (self.num_envs, self.num_actions):
            raise ValueError(f"actions must have shape {(self.num_envs, self.num_actions)}, got {tuple(actions.shape)}")
        into = 1 - self._cur
        if self.is_cuda:
            self._torch_stream.wait_stream(torch.cuda.current_stream(self.torch_device))
            with torch.cuda.stream(self._torch_stream):
                self._copy_actions(actions)
            if self._graphs is not None:
                wp.capture_launch(self._graphs[into], stream=self._stream)
            else:
                with wp.ScopedStream(self._stream):
                    self._device_step(into)
            torch.cuda.current_stream(self.torch_device).wait_stream(self._torch_stream)
        else:
            self._copy_actions(actions)
            self._device_step(into)
        self._cur = into
        self._extras["log"] = self._log()
        return self._obs[into], self._t_reward, self._t_done, self._extras

    def _copy_actions(self, actions):
        """The policy's action rows into the robots' action buffers (robot r's block of columns)."""
        if self.robot_count == 1:
            self._t_actions.copy_(actions)
            return
        A = self.robot_actions
        for k, t in enumerate(self._t_robot_actions):
            t.copy_(actions[:, k * A:(k + 1) * A])

    def _log(self) -> dict:
        import torch

        last = self._t_last
        log = {}
        for k, name in enumerate(self.term_names):
            log[f"Episode_Reward/{name}"] = torch.nanmean(last["sums"][:, k])
        log["Metrics/tracking_score"] = torch.nanmean(last["track"])
        log["Metrics/tracking_score_alive"] = torch.nanmean(last["track_alive"])
        log["Metrics/contact_lost_share"] = torch.nanmean(last["contact_lost"])
        log["Metrics/episode_length_s"] = torch.nanmean(last["length"]) * self.dt
        return log

    def reset(self, mask=None):
        """Reset the worlds in ``mask`` (torch/numpy bool [num_envs]; all when None) and observe."""
        if mask is None:
            self.episode.ep.reset.fill_(True)
        else:
            m = np.asarray(mask.detach().cpu() if hasattr(mask, "detach") else mask, dtype=bool)
            if m.shape != (self.num_envs,):
                raise ValueError(f"reset mask must have shape ({self.num_envs},), got {m.shape}")
            self.episode.ep.reset.assign(m)
        self._reset_and_observe()
        return self.get_observations()

    def _reset_and_observe(self, sample: bool = True):
        """Reset the worlds in the reset mask and observe into the other buffer set."""
        import warp as wp

        into = 1 - self._cur
        ctx = wp.ScopedStream(self._stream) if self.is_cuda else contextlib.nullcontext()
        with ctx:
            self._reset_masked(sample=sample)
            self._observe(into)
        self._cur = into

    def start_episodes(self, clip, frame=None, mask=None):
        """Start new episodes on given reference clips (indices) and start frames in the masked worlds.

        ``clip`` and ``frame`` are per-world integer arrays (or scalars); ``frame`` defaults to 0.
        Evaluation uses this to run every policy on the same reference trajectories.
        """
        W, ep = self.num_envs, self.episode.ep
        m = np.ones(W, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        c = np.broadcast_to(np.asarray(clip, dtype=np.int64), (W,))
        f = np.broadcast_to(np.asarray(0 if frame is None else frame, dtype=np.int64), (W,))
        if np.any((c < 0) | (c >= self.clip_count)):
            raise ValueError(f"clip indices must be in [0, {self.clip_count}), got {c[m]}")
        lengths = self.bank.clip_length[c]
        if np.any((f < 0) | (f >= lengths - 1)):
            raise ValueError("start frames must leave at least one step before their clip's end")
        clips, frames = ep.clip.numpy().copy(), ep.frame.numpy().copy()
        clips[m], frames[m] = c[m], f[m]
        ep.clip.assign(clips.astype(np.int32))
        ep.frame.assign(frames.astype(np.int32))
        ep.reset.assign(m)
        self._reset_and_observe(sample=False)
        return self.get_observations()

    def object_tilt(self) -> np.ndarray:
        """Each world's object tilt from upright [rad], numpy [num_envs] (a host read: for evaluation)."""
        q = self.state0.body_q.numpy().reshape(self.num_envs, self.index.body_count, 7)[:, self.index.object.body, 3:]
        up_z = 1.0 - 2.0 * (q[:, 0] ** 2 + q[:, 1] ** 2)  # z of the body's z axis
        return np.arccos(np.clip(up_z, -1.0, 1.0))

    def update_clip_curriculum(self):
        """``reset.clip_curriculum``: fold the episodes finished since the last call into each clip's score
        and rewrite the reset's pool (a host read and write; the trainer calls it once per iteration).
        Returns the new pool (clip ids), or None without a curriculum."""
        if self.clip_curriculum is None:
            return None
        self.clip_pool_ids = self.clip_curriculum.update(self.resets.clip_pool, self._stream)
        return self.clip_pool_ids

    def clear_episode_stats(self):
        """Forget the last finished episodes' statistics (NaN until a world finishes again)."""
        self.episode.clear_stats()

    # ------------------------------------------------------------------ inspection
    @property
    def state0(self):
        """The Newton state the policy sees (the physics stage's; the same object after every step)."""
        return self.physics.state0

    @property
    def solver(self):
        return self.physics.solver

    @property
    def nconmax(self) -> int:
        return self.physics.nconmax

    @property
    def njmax(self) -> int:
        return self.physics.njmax

    def set_command(self, velocity, mask=None):
        """Drive the policy with a user target velocity (vx, vy, yaw rate) in the object-plane frame
        instead of the reference clip, in the masked worlds (all when None). ``None`` velocity goes
        back to the clip."""
        m = np.ones(self.num_envs, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        for o in self.observations:
            o.set_command(velocity, m)

    def diagnostics(self) -> dict:
        """Device counters read back to the host (call between iterations, not every step)."""
        from robotmover.kernels.episode import REASONS

        counts = self.episode.reason_count.numpy()
        overflow = self.physics.overflow_count.numpy()
        return {
            "nan_resets": int(self.episode.nan_count.numpy()[0]),
            "overflow_steps": int(overflow[0]),
            "solver_limit_steps": int(overflow[1]),
            "solver_iterations": self.physics.iteration_stats(),
            "terminations": dict(zip(REASONS, counts[:-1].tolist(), strict=True)),
            "episodes": int(counts[-1]),
            "ik_residual_max": float(self.resets.ik_residual.numpy().max()),
            "nconmax": self.nconmax,
            "njmax": self.njmax,
        }

    def snapshot(self) -> dict:
        """Host copies (never views: Warp CPU arrays share memory) of the state a rollout writer or a
        test needs; chains and gripper values are robot 0's (two robots: every robot's under ``robots_*``,
        and each robot's human reference chain under ``ref_arm_nodes``)."""
        ix, W, ep = self.index, self.num_envs, self.episode.ep
        c, ref = self.chain.chains, self.reference.frame
        arrays = {
            "body_q": (self.state0.body_q, (W, ix.body_count, 7)),
            "joint_q": (self.state0.joint_q, (W, ix.coord_count)),
            "robot_nodes": (c.nodes[:, 0], None),
            "robot_node_count": (c.node_count[:, 0], None),
            "ref_nodes": (ref.nodes, None),
            "ref_obj_pos": (ref.obj_pos, None),
            "ref_obj_quat": (ref.obj_quat, None),
            "gripper_contact": (self.gripper_contact, None),
            "gripper_force": (self._robot0.gripper_force, None),
            "terms": (self.rewards.terms if self.robot_count == 1 else self.rewards.terms[0], None),
            "clip": (ep.clip, None),
            "frame": (ep.frame, None),
            "track_sum": (self.rewards.track_sum, None),
            "episode_length": (ep.length, None),
        }
        if self.robot_count > 1:
            arrays.update({
                "robots_nodes": (c.nodes, None),
                "robots_node_count": (c.node_count, None),
                "robots_gripper_contact": (self.contact.result.gripper_contact, None),
                "robots_gripper_force": (self.contact.sums.gripper_force, None),
                "robots_terms": (self.rewards.terms, None),
                "base_pose": (self.resets.base_pose, None),
            })
        out = {}
        for name, (a, shape) in arrays.items():
            v = np.array(a.numpy(), copy=True)
            out[name] = v.reshape(shape) if shape else v
        if self.two_arm:
            out["ref_arm_nodes"] = self._reference_arm_nodes(out["clip"], out["frame"])
        return out

    @property
    def two_arm(self) -> bool:
        """Whether every clip of the bank is a two-arm clip (both hands' chains exist)."""
        return bool(np.all(self.bank.two_arm_style != 0))

    def _reference_arm_nodes(self, clip: np.ndarray, frame: np.ndarray, world: int | None = None) -> np.ndarray:
        """Both arms' human chains at each world's (clip, frame), aligned onto the world [m],
        numpy [num_envs, 2, 6, 3] (0 left, 1 right; a host computation for rollouts). ``world``: the
        arrays are that one world's ([1]) and so is the result."""
        b = self.bank
        f = np.minimum(frame, b.clip_length[clip] - 1)
        nodes = b.arm_chain_nodes[b.clip_start[clip] + f].astype(np.float64)  # [W, 2, 6, 3]
        align = self.resets.placement.align
        a = (align.numpy() if world is None else align[world:world + 1].numpy()).astype(np.float64)  # (dx, dy, dyaw)
        c, s = np.cos(a[:, 2])[:, None, None], np.sin(a[:, 2])[:, None, None]
        x, y = nodes[..., 0], nodes[..., 1]
        return np.stack([c * x - s * y + a[:, 0, None, None], s * x + c * y + a[:, 1, None, None], nodes[..., 2]],
                        axis=-1)

    def rollout_chains(self, snap: dict, world: int = 0, *, show_reference: bool = True) -> tuple[dict, dict]:
        """The chains a rollout of ``world`` draws from a :meth:`snapshot`: ``(chains, valid)`` for
        ``RolloutWriter.add_frame``. ``human`` (the chain the robot imitates: the bank's or the
        aggregated one), ``human_left`` / ``human_right`` for two-arm sets, ``robot`` (robot 0) and,
        with two robots, ``robot_1``."""
        chains, valid = {"human": snap["ref_nodes"][world]}, {"human": show_reference}
        if "ref_arm_nodes" in snap:
            for k, arm in enumerate(("left", "right")):
                chains[f"human_{arm}"] = snap["ref_arm_nodes"][world, k]
                valid[f"human_{arm}"] = show_reference
            if self.robot_count > 1:
                valid["human"] = False  # each robot imitates its own arm's chain: the bank chain is not used
        if self.robot_count == 1:
            n = int(snap["robot_node_count"][world])
            chains["robot"], valid["robot"] = snap["robot_nodes"][world, :max(n, 2)], n > 0
            return chains, valid
        for k in range(self.robot_count):
            name = "robot" if k == 0 else f"robot_{k}"
            n = int(snap["robots_node_count"][world, k])
            chains[name], valid[name] = snap["robots_nodes"][world, k, :max(n, 2)], n > 0
        return chains, valid

    def close(self):
        self._graphs = None
