"""Sim2sim player: an exported (ONNX) policy and the exported (ONNX) CMG driving the G1 in a
plain MuJoCo loop — no torch models, no batched environment, no rsl_rl.

What a deployment loop does: every 20 ms read the state, build the actor observation, run the
CMG one step under the command, run the policy, add the residual to the reference, clip to the
joint limits, hold it for four 5 ms physics steps. The episode is written to MCAP (the same
format as eval-policy), so it can be opened in Foxglove or reviewed in Rerun.

    python -m runlab.policy.player --policy-run DIR [--variant run] [--command 1.0,0,0]
        [--seconds 10] [--out episode.mcap] [--viewer]
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import torch

from runlab.sim import frames
from runlab.sim.balance import BalanceGains, state_feedback
from runlab.sim.config import SimConfig
from runlab.sim.env import lowest_foot_point
from runlab.sim.model import SimModel, build_sim_model
from runlab.sim.observations import ObservationInputs, actor_observation
from runlab.sim.prior_command import PriorSpeedFeedback
from runlab.sim.variants import variant_from_config


@dataclass
class PlayerResult:
    steps: int
    fell: bool
    qpos: np.ndarray
    qvel: np.ndarray
    q_ref: np.ndarray
    command: np.ndarray
    velocity: np.ndarray
    action: np.ndarray
    joint_target: np.ndarray


class OnnxPolicy:
    """An exported rsl_rl actor; its recurrent state (LSTM h and c, GRU h, none for an MLP) is
    whatever the file declares after ``obs``, fed back from the matching outputs."""

    def __init__(self, path: Path):
        import onnxruntime as ort

        self.sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        inputs = self.sess.get_inputs()
        self.obs_name = inputs[0].name
        self.state = {i.name: np.zeros(i.shape, np.float32) for i in inputs[1:]}

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        a, *state = self.sess.run(None, {self.obs_name: obs[None].astype(np.float32), **self.state})
        self.state = dict(zip(self.state, state, strict=True))
        return a[0]


class OnnxCMG:
    def __init__(self, path: Path, start: np.ndarray):
        import onnxruntime as ort

        self.sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        self.motion = start.astype(np.float32)[None]

    def __call__(self, command: np.ndarray) -> np.ndarray:
        (self.motion,) = self.sess.run(
            None, {"motion": self.motion, "command": command.astype(np.float32)[None]}
        )
        return self.motion[0]


def play(
    sim: SimModel,
    cfg: SimConfig,
    policy_path: Path,
    cmg_path: Path | None,
    standing: np.ndarray,
    commands: np.ndarray,
    residual: bool = True,
    viewer: bool = False,
    actor_reference: bool = False,
    balance: BalanceGains | None = None,
    prior_feedback: PriorSpeedFeedback | None = None,
) -> PlayerResult:
    """Run ``len(commands)`` control steps; stops early on a fall. ``prior_feedback``
    conditions the CMG on the measured speed as the training environment does."""
    feedback = prior_feedback or PriorSpeedFeedback()
    speed = np.zeros(3)  # the low-passed (vx, vy, ωz); the robot starts at rest
    m = sim.model
    d = mujoco.MjData(m)
    q_default = torch.as_tensor(sim.g1.default_qpos("default")[7:], dtype=torch.float32)
    lower, upper = sim.g1.lower, sim.g1.upper
    scale = sim.actuation.action_scale
    d.qpos[2], d.qpos[3] = 0.8, 1.0
    d.qpos[sim.qpos_adr] = standing[:29]
    mujoco.mj_forward(m, d)
    d.qpos[2] -= lowest_foot_point(m, d, sim.foot_geoms) - float(
        cfg.sim["episode"]["spawn_height_margin"]
    )
    joints = slice(0, sim.num_joints)  # the PD actuators; motor-friction dampers take no ctrl
    d.ctrl[joints] = standing[:29]
    mujoco.mj_forward(m, d)
    policy = OnnxPolicy(policy_path)
    cmg = OnnxCMG(cmg_path, standing) if cmg_path else None
    ep = cfg.sim["episode"]
    min_up = np.cos(np.deg2rad(ep["max_tilt_deg"]))
    last_action = np.zeros(29, np.float32)
    rec: dict[str, list[np.ndarray]] = {
        k: [] for k in PlayerResult.__dataclass_fields__ if k not in ("steps", "fell")
    }
    handle = mujoco.viewer.launch_passive(m, d) if viewer else None

    def prior_command(c: np.ndarray) -> np.ndarray:
        return feedback.command(torch.as_tensor(c), torch.as_tensor(speed)).numpy()

    ref = cmg(prior_command(commands[0])) if cmg else np.r_[q_default.numpy(), np.zeros(29)]
    fell = False
    for t in range(len(commands)):
        qpos = torch.as_tensor(d.qpos[None], dtype=torch.float32)
        qvel = torch.as_tensor(d.qvel[None], dtype=torch.float32)
        quat = qpos[:, 3:7]
        x = ObservationInputs(
            omega_b=qvel[:, 3:6],
            gravity_b=frames.projected_gravity(quat),
            command=torch.as_tensor(commands[t][None], dtype=torch.float32),
            q=qpos[:, 7:],
            qd=qvel[:, 6:],
            last_action=torch.as_tensor(last_action[None]),
            v_b=frames.rotate_inverse(quat, qvel[:, :3]),
            q_ref=torch.as_tensor(ref[None, :29], dtype=torch.float32),
            qd_ref=torch.as_tensor(ref[None, 29:], dtype=torch.float32),
        )
        obs = actor_observation(x, q_default, actor_reference)[0].numpy()
        a = np.clip(policy(obs), -10.0, 10.0)
        base = ref[:29] if residual else q_default.numpy()
        if balance is not None:
            contact = torch.as_tensor(d.sensordata[sim.foot_contact_adr] > 0.5)[None]
            cmd = torch.as_tensor(commands[t][None], dtype=torch.float32)
            base = base + state_feedback(balance, qpos, qvel, contact, cmd)[0].double().numpy()
        target = np.clip(base + scale * a, lower, upper)
        d.ctrl[joints] = target
        mujoco.mj_step(m, d, nstep=cfg.decimation)
        if handle is not None:
            handle.sync()
        heading = frames.yaw(torch.as_tensor(d.qpos[None, 3:7], dtype=torch.float32))
        v = frames.to_heading(torch.as_tensor(d.qvel[None, :3], dtype=torch.float32), heading)[
            0
        ].numpy()
        g = frames.projected_gravity(torch.as_tensor(d.qpos[None, 3:7], dtype=torch.float32))[
            0
        ].numpy()
        wz = float(-(g * d.qvel[3:6]).sum())
        speed = feedback.filtered(
            torch.as_tensor(speed), torch.as_tensor(np.r_[v, wz]), cfg.control_dt
        ).numpy()
        step = {
            "qpos": d.qpos.copy(),
            "qvel": d.qvel.copy(),
            "q_ref": ref[:29].copy(),
            "command": commands[t],
            "velocity": np.r_[v, wz],
            "action": a,
            "joint_target": target,
        }
        for key, value in step.items():
            rec[key].append(np.asarray(value, np.float64))
        last_action = a.astype(np.float32)
        if d.qpos[2] < ep["min_base_height"] or -g[2] < min_up:
            fell = True
            break
        if cmg is not None and t + 1 < len(commands):
            ref = cmg(prior_command(commands[t + 1]))
    if handle is not None:
        handle.close()
    return PlayerResult(len(rec["qpos"]), fell, **{k: np.stack(v) for k, v in rec.items()})


def _parse_command(text: str) -> np.ndarray:
    parts = [float(x) for x in text.split(",")]
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"--command takes vx,vy,wz, got {text!r}")
    return np.array(parts)


def find_artifacts(policy_run: Path, variant: str) -> dict[str, Any]:
    info = json.loads((policy_run / "run.json").read_text())
    pcfg = info["policy_config"]
    cmg_dir = Path(info["cmg_run"]) / "cmg" / f"seed{pcfg['cmg_seed']}"
    cmg_onnx = cmg_dir / "cmg.onnx"
    if not cmg_onnx.is_file():
        from runlab.models.export import export_onnx

        export_onnx(cmg_dir / "generator.pt", cmg_onnx)
    v = pcfg["variants"][variant]
    return {
        "policy": policy_run / variant / "policy.onnx",
        "cmg": cmg_onnx,
        "generator": Path(info["generator"]),
        "sim_config": SimConfig(info["sim_config"]).with_overrides(["randomization.enabled=false"]),
        "residual": v.get("residual", True),
        "use_cmg": v.get("use_cmg", True),
        "actor_reference": v.get("actor_reference", False),
        "balance": v.get("balance", False),
        "prior_feedback": variant_from_config(variant, pcfg["variants"]).prior_feedback,
    }


def main(argv: list[str] | None = None) -> None:
    from runlab.models.checkpoint import load_generator
    from runlab.sim.episode import EpisodeLog
    from runlab.sim.mcap_log import write_episode

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy-run", type=Path, required=True, help="a train-policy run folder")
    ap.add_argument("--variant", default="run")
    ap.add_argument("--command", type=_parse_command, default=np.array([1.0, 0.0, 0.0]))
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--out", type=Path, help="write the episode to this MCAP file")
    ap.add_argument("--viewer", action="store_true", help="watch it in MuJoCo's passive viewer")
    args = ap.parse_args(argv)
    art = find_artifacts(args.policy_run, args.variant)
    cfg = art["sim_config"]
    sim = build_sim_model(cfg)
    gen = load_generator(art["generator"])
    steps = round(args.seconds / cfg.control_dt)
    commands = np.repeat(args.command[None], steps, 0)
    cmg = art["cmg"] if art["use_cmg"] else None
    start = gen.standing.numpy().astype(np.float64)
    result = play(
        sim,
        cfg,
        art["policy"],
        cmg,
        start,
        commands,
        art["residual"],
        args.viewer,
        art["actor_reference"],
        BalanceGains.from_dict(cfg.raw.get("balance")) if art["balance"] else None,
        art["prior_feedback"],
    )
    speed = result.velocity[max(0, result.steps // 4) :, 0].mean() if result.steps else float("nan")
    print(
        f"{args.variant}: {result.steps} steps ({result.steps * cfg.control_dt:.1f} s), "
        f"{'fell' if result.fell else 'no fall'}; mean vx {speed:.2f} m/s for {args.command[0]:.2f}"
    )
    if args.out:
        n = result.steps
        zeros = np.zeros((n, 29))
        log = EpisodeLog(
            name=f"sim2sim_{args.variant}",
            fps=1 / cfg.control_dt,
            joint_names=sim.g1.joint_names,
            time=np.arange(1, n + 1) * cfg.control_dt,
            qpos=result.qpos,
            qvel=result.qvel,
            joint_torque=zeros,
            q_ref=result.q_ref,
            qd_ref=zeros,
            command=result.command,
            velocity=result.velocity,
            actor_obs=np.zeros((n, 0)),
            critic_obs=np.zeros((n, 0)),
            action=result.action,
            joint_target=result.joint_target,
            reward=np.zeros(n),
            reward_terms={},
            done=np.arange(n) == n - 1,
            fell=result.fell,
            meta={"player": "sim2sim", "variant": args.variant},
        )
        write_episode(args.out, log)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
