"""Policy export: TorchScript and ONNX through rsl-rl's exporters, with everything a controller needs beside them.

The exported policy maps the policy observation (raw, as the environment packs it; 47 columns for Spot) to
the raw action (before the environment's clip and scale), deterministically (the Gaussian's
mean), the observation normalizer inside (rsl-rl's ``MLPModel.as_jit`` / ``as_onnx``).
``policy.json`` beside it records what a controller must do around the network: observation and
action layouts, joint order, PD gains and effort limits, joint limits, the nominal pose the
action offsets are added to, action clip and scales, control and physics rates, robotmover's
version. The ONNX file carries the same in its ``metadata_props`` (the whole JSON under
``robotmover_policy``, and flat comma-separated entries in the style of mjlab / Isaac Lab:
``joint_names``, ``joint_stiffness``, ``joint_damping``, ``default_joint_pos``, ``action_scale``, ...).
"""

from __future__ import annotations

import json
import pathlib

__all__ = ["export_policy", "onnx_metadata", "policy_metadata", "robot_constants"]


def robot_constants(env_cfg) -> dict:
    """The robot as the simulation has it (a 1-world CPU env): joint order and groups, PD gains,
    limits, the nominal pose, the action columns.

    The gains are read from the solver's MuJoCo position actuators, the nominal arm pose is the
    reset IK's solution for the nominal placement (object straight ahead at the reach). The legs are
    described with their servos even where training welded them (SD's default, listed in
    ``welded_in_simulation``): the robot a controller drives has leg joints, and the policy's
    observation holds them at home.
    """
    import dataclasses

    import numpy as np

    from robotmover.env import MoveEnv

    welded = env_cfg.welds_legs
    env = MoveEnv(dataclasses.replace(env_cfg, num_envs=1, device="cpu", weld_legs=False))
    try:
        r, spec = env.robot, env.robot_spec
        joints = list(r.motor_names)
        m = env.solver.mj_model
        names = [m.joint(int(m.actuator_trnid[a, 0])).name for a in range(m.nu)]
        kp, kd, effort = {}, {}, {}
        for a, full in enumerate(names):
            j = next((n for n in joints if full == n or full.endswith("_" + n)), None)
            if j is not None:
                kp[j] = float(m.actuator_gainprm[a, 0])
                kd[j] = float(-m.actuator_biasprm[a, 2])
                effort[j] = float(m.actuator_forcerange[a, 1]) if m.actuator_forcelimited[a] else None
        missing = [j for j in joints if j not in kp]
        if missing:
            raise ValueError(f"no position actuator found for joints {missing}")
        nominal = np.asarray(r.home, dtype=np.float32).astype(np.float64)  # as the simulation holds it
        nominal[list(r.arm_motors)] = env.resets.ik_init.numpy()[0]
        nominal[r.gripper_motor] = env.resets.pose.finger_nominal  # the finger's zero-action target
        return {
            "joints": joints, "arm_motors": list(r.arm_motors), "gripper_motor": r.gripper_motor,
            "observed_joints": len(r.observed_motors), "actions": list(r.action_names(env_cfg.mode)),
            "kp": [kp[j] for j in joints], "kd": [kd[j] for j in joints], "effort_limit": [effort[j] for j in joints],
            "lower": env.act.amap.motor_lower.numpy().tolist(), "upper": env.act.amap.motor_upper.numpy().tolist(),
            "nominal": nominal.tolist(), "home_pose": spec.home_pose(), "gripper_closed": spec.gripper_closed,
            "gripper_open": spec.gripper_open, "stand_height": spec.stand_height,
            "action_scale": [float(v) for v in env.action_scale()],
            "critic_chain_segments": env.observation.chain_segments,
            "base_height_range": list(spec.base_height_range), "sim_dt": env.sim_dt, "substeps": env.substeps,
            "welded_in_simulation": [joints[m] for m in r.leg_motors] if welded else [],
        }
    finally:
        env.close()


def _action_layout(sd: bool, robot: dict) -> list[list]:
    """``[what, start, end]`` of every action block (the columns of ``RobotLayout.action_names``)."""
    if not sd:
        n = len(robot["joints"])
        return [[f"joint target offsets [rad], joints[0:{n}]", 0, n]]
    arm, g = robot["arm_motors"], robot["gripper_motor"]
    n = len(arm)
    return [["base linear velocity (vx, vy, vz) [m/s], robot frame", 0, 3],
            ["base angular velocity (wx, wy, wz) [rad/s], robot frame", 3, 6],
            [f"arm joint target offsets [rad], joints[{arm[0]}:{arm[-1] + 1}]", 6, 6 + n],
            [f"gripper target offset [rad], joints[{g}]", 6 + n, 7 + n]]


def policy_metadata(env_cfg, data: dict, robot: dict | None = None) -> dict:
    """Everything a controller needs beside the network (``robot``: :func:`robot_constants`, built when None)."""
    import robotmover
    from robotmover.kernels.obs import critic_dim, observation_layout, policy_dim

    sd = env_cfg.mode == "sd"
    robot = robot or robot_constants(env_cfg)
    joints = robot["joints"]
    by_name = lambda values: dict(zip(joints, values, strict=True))  # noqa: E731
    J = robot["observed_joints"]
    R = env_cfg.robot_count
    return {
        "format": "robotmover-policy-2",
        "robotmover_version": robotmover.__version__,
        "object": env_cfg.object, "robot": env_cfg.robot, "mode": env_cfg.mode, "method": env_cfg.method,
        "iteration": int(data["iteration"]),
        "control_rate_hz": 1.0 / env_cfg.control_dt,
        "physics": {"dt": robot["sim_dt"], "substeps": robot["substeps"],
                    "note": "each control step holds the PD targets for `substeps` physics steps of `dt` s"},
        "pd": {
            "kp": by_name(robot["kp"]), "kd": by_name(robot["kd"]), "effort_limit": by_name(robot["effort_limit"]),
            "law": "tau = clamp(kp * (target - q) - kd * qd, -effort_limit, effort_limit) [N m], per joint",
        },
        "joint_limits": {"lower": by_name(robot["lower"]), "upper": by_name(robot["upper"]),
                         "note": "targets are clamped to these [rad]"},
        "nominal_pose": {
            **by_name(robot["nominal"]),
            "note": "the pose action offsets are added to: legs at home, arm at the reset IK's grasp for the "
                    "nominal placement (the simulation re-solves it for each episode's actual placement; use the "
                    "measured grasp configuration at the start of a real episode), gripper closed",
        },
        "gripper": {"closed": robot["gripper_closed"], "open": robot["gripper_open"],
                    "note": f"observation[{policy_dim(J) - 2}] = (q_gripper - closed) / (open - closed)"},
        "start": {"mode": env_cfg.reset.start,
                  "note": "grasped: episodes start with the jaw on the grasp and the gripper closed on it (the nominal "
                          "above); open: the arm starts `standoff` m back from the grasp along its approach with the "
                          "gripper open, its nominal target half-closed and its action spanning open (-1) to the "
                          "holding squeeze (+1)",
                  **({"standoff": env_cfg.reset.standoff} if env_cfg.reset.start == "open" else {})},
        "robot_count": R,
        "observation": {"dim": R * policy_dim(J), "layout": observation_layout(J),
                        "critic_dim": R * critic_dim(J, robot["critic_chain_segments"]),
                        **({"note": f"{R} robots: robot r's block is columns [r * {policy_dim(J)}, (r + 1) * "
                                    f"{policy_dim(J)}), each laid out as `layout`"} if R > 1 else {})},
        "joints": list(joints),
        "welded_in_simulation": {
            "joints": robot["welded_in_simulation"],
            "note": "trained with these joints welded at home (no servo, no DOF): the policy saw them at their "
                    "home angle with zero velocity; hold them there, or feed the observation those values"},
        "action": {
            "dim": R * len(robot["actions"]),
            **({"robots": f"{R} robots: robot r's block is columns [r * {len(robot['actions'])}, (r + 1) * "
                          f"{len(robot['actions'])}), each laid out as `layout`"} if R > 1 else {}),
            "layout": _action_layout(sd, robot),
            "clip": env_cfg.action.clip,
            "scale": robot["action_scale"],
            "processing": "target = nominal + scale * clip(action, -clip, clip); the nominal is the grasp pose "
                          "at the episode's start (legs home, arm at its grasp configuration, gripper closed); "
                          "base velocities are scale * clip(action)",
            "home_pose": robot["home_pose"],
            **({"base_height_range": robot["base_height_range"],
                "base": "SD: the commanded body-frame twist moves the base kinematically; its height is kept in "
                        "base_height_range [m]"} if sd else {}),
        },
    }


def onnx_metadata(meta: dict) -> dict[str, str]:
    """``metadata_props`` of the ONNX file: the whole ``policy.json`` plus flat mjlab-style entries."""
    joints = meta["joints"]

    def csv(values):
        return ",".join(f"{float(v):.6g}" if v is not None else "inf" for v in values)

    a = meta["action"]
    return {
        "robotmover_policy": json.dumps(meta),
        "robotmover_version": meta["robotmover_version"],
        "mode": meta["mode"],
        "observation_dim": str(meta["observation"]["dim"]),
        "action_dim": str(a["dim"]),
        "control_rate_hz": f"{meta['control_rate_hz']:g}",
        "joint_names": ",".join(joints),
        "joint_stiffness": csv(meta["pd"]["kp"][j] for j in joints),
        "joint_damping": csv(meta["pd"]["kd"][j] for j in joints),
        "effort_limit": csv(meta["pd"]["effort_limit"][j] for j in joints),
        "default_joint_pos": csv(meta["nominal_pose"][j] for j in joints),
        "action_scale": csv(a["scale"]),
        "action_clip": f"{a['clip']:g}",
        "observation_layout": json.dumps(meta["observation"]["layout"]),
        "action_layout": json.dumps(a["layout"]),
    }


def export_policy(checkpoint, out_dir, *, onnx: bool = True) -> dict:
    """Write ``policy.pt`` (TorchScript), ``policy.onnx`` and ``policy.json`` for ``checkpoint``.

    Returns the written paths. The network is rebuilt on the CPU from the checkpoint alone and
    exported through rsl-rl's ``MLPModel.as_jit`` / ``as_onnx`` (normalizer included); the
    robot's constants come from a one-world CPU environment.
    """
    import torch
    from tensordict import TensorDict

    from robotmover.files import check_writable

    from .checkpoint import actor_from_checkpoint, load_checkpoint
    from .config import config_from_dict

    check_writable(out_dir, what="export folder")
    data = load_checkpoint(checkpoint)
    cfg = config_from_dict(data["config"])
    meta = policy_metadata(cfg.env, data)
    o = meta["observation"]
    obs = TensorDict({"policy": torch.zeros(1, o["dim"]), "critic": torch.zeros(1, o["critic_dim"])}, batch_size=[1])
    actor = actor_from_checkpoint(data, obs, meta["action"]["dim"])
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"torchscript": out / "policy.pt"}
    torch.jit.script(actor.as_jit().cpu().eval()).save(str(paths["torchscript"]))
    if onnx:
        import onnx as onnx_lib

        paths["onnx"] = out / "policy.onnx"
        model = actor.as_onnx(verbose=False).cpu().eval()
        torch.onnx.export(model, model.get_dummy_inputs(), str(paths["onnx"]), input_names=["obs"],
                          output_names=["actions"], dynamic_axes={"obs": {0: "batch"}, "actions": {0: "batch"}},
                          opset_version=18, dynamo=False)
        proto = onnx_lib.load(str(paths["onnx"]))
        for key, value in onnx_metadata(meta).items():
            entry = proto.metadata_props.add()
            entry.key, entry.value = key, value
        onnx_lib.save(proto, str(paths["onnx"]))
    paths["metadata"] = out / "policy.json"
    paths["metadata"].write_text(json.dumps(meta, indent=2))
    return {k: str(v) for k, v in paths.items()}
