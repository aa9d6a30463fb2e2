"""Policy evaluation episodes as MCAP files (protobuf), one episode per file.

MCAP with embedded protobuf schemas opens in Foxglove and in any MCAP reader without runlab: the
base pose is a standard ``foxglove.FrameTransforms`` on ``/tf``, and runlab's own messages
(``runlab.sim``, see ``proto/runlab_sim.proto``) carry their schema in the file. Arrays are stored
as float64 (``double``), so reading a file gives back exactly the arrays that were logged.
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from google.protobuf.message import Message
from mcap.reader import make_reader
from mcap.well_known import MessageEncoding
from mcap.writer import MCAP0_MAGIC, CompressionType
from mcap_protobuf.writer import Writer

from runlab.sim.episode import EpisodeLog, MetaValue
from runlab.sim.proto import EpisodeInfo, JointState, PolicyStep

TOPIC_EPISODE = "/runlab/episode"
TOPIC_TF = "/tf"
TOPIC_JOINTS = "/joint_states"
TOPIC_STEP = "/runlab/step"
SCHEMAS = {
    TOPIC_EPISODE: EpisodeInfo.DESCRIPTOR.full_name,
    TOPIC_TF: FrameTransforms.DESCRIPTOR.full_name,
    TOPIC_JOINTS: JointState.DESCRIPTOR.full_name,
    TOPIC_STEP: PolicyStep.DESCRIPTOR.full_name,
}
WORLD_FRAME = "world"
BASE_FRAME = "pelvis"  # the G1's free-floating root body
SUFFIX = ".mcap"


class EpisodeFileError(ValueError):
    """A file is not a complete, readable runlab episode log."""

    def __init__(self, path: Path, problem: str) -> None:
        super().__init__(f"{path}: {problem}")
        self.path = path
        self.problem = problem


def write_episode(path: str | Path, episode: EpisodeLog) -> Path:
    """Write ``episode`` to ``path`` (chunked, zstd). The file appears only when complete: it is
    written beside the target under a hidden ``.part`` name and renamed."""
    path = Path(path)
    stamps = _nanoseconds(episode)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.part")
    try:
        with open(tmp, "xb") as f:
            _write(f, episode, stamps)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def read_episode(path: str | Path) -> EpisodeLog:
    """Read one episode; raises :class:`EpisodeFileError` (a ``ValueError``) naming the file and
    the problem when it is not MCAP, truncated, or not a runlab episode."""
    path = Path(path)
    with open(path, "rb") as f:
        if f.read(len(MCAP0_MAGIC)) != MCAP0_MAGIC:
            raise EpisodeFileError(path, "not an MCAP file (no MCAP magic at the start)")
        f.seek(-len(MCAP0_MAGIC), os.SEEK_END)
        if f.read() != MCAP0_MAGIC:
            raise EpisodeFileError(
                path, "truncated MCAP: no closing magic (writing never finished)"
            )
        f.seek(0)
        try:
            return _read(f, path)
        except EpisodeFileError:
            raise
        except Exception as e:  # the mcap, zstd and protobuf decoders each raise their own types
            detail = str(e) or type(e).__name__
            raise EpisodeFileError(path, f"corrupt or truncated MCAP: {detail}") from e


def read_episodes(folder: str | Path) -> list[EpisodeLog]:
    """Every ``*.mcap`` episode in ``folder``, sorted by file name."""
    folder = Path(folder)
    if not folder.is_dir():
        raise NotADirectoryError(f"no episode folder at {folder}")
    return [read_episode(p) for p in sorted(folder.glob(f"*{SUFFIX}"))]


def _nanoseconds(episode: EpisodeLog) -> np.ndarray:
    t = episode.time
    if not np.all(np.isfinite(t)) or np.any(t < 0):
        raise ValueError(f"episode {episode.name!r}: time must be finite and >= 0 to be logged")
    return np.round(t * 1e9).astype(np.int64)


def _write(stream: IO[bytes], ep: EpisodeLog, stamps: np.ndarray) -> None:
    writer = Writer(stream, compression=CompressionType.ZSTD)
    start = int(stamps[0]) if len(stamps) else 0
    writer.write_message(TOPIC_EPISODE, _info(ep), start, start, 0)
    for i, ns in enumerate(int(s) for s in stamps):
        for topic, message in (
            (TOPIC_TF, _transforms(ep, i, ns)),
            (TOPIC_JOINTS, _joint_state(ep, i, ns)),
            (TOPIC_STEP, _policy_step(ep, i, ns)),
        ):
            writer.write_message(topic, message, ns, ns, i)
    writer.finish()


def _info(ep: EpisodeLog) -> Any:
    info = EpisodeInfo(
        name=ep.name,
        fps=ep.fps,
        joint_names=ep.joint_names,
        fell=ep.fell,
        length=ep.n_steps,
        actor_obs_dim=ep.actor_obs.shape[1],
        critic_obs_dim=ep.critic_obs.shape[1],
        reward_terms=list(ep.reward_terms),
    )
    for key, value in ep.meta.items():
        slot = info.meta[key]
        if isinstance(value, bool):  # before int: bool is an int
            slot.flag = value
        elif isinstance(value, int):
            slot.integer = value
        elif isinstance(value, float):
            slot.real = value
        else:
            slot.text = value
    return info


def _transforms(ep: EpisodeLog, i: int, ns: int) -> FrameTransforms:
    msg = FrameTransforms()
    tf = msg.transforms.add(parent_frame_id=WORLD_FRAME, child_frame_id=BASE_FRAME)
    tf.timestamp.FromNanoseconds(ns)
    x, y, z = ep.qpos[i, :3]
    tf.translation.x, tf.translation.y, tf.translation.z = x, y, z
    w, qx, qy, qz = ep.qpos[i, 3:7]  # runlab's w x y z -> foxglove's x y z w fields
    tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = qx, qy, qz, w
    return msg


def _joint_state(ep: EpisodeLog, i: int, ns: int) -> Any:
    msg = JointState(
        name=ep.joint_names,
        position=ep.qpos[i, 7:],
        velocity=ep.qvel[i, 6:],
        effort=ep.joint_torque[i],
        base_velocity=ep.qvel[i, :6],
    )
    msg.timestamp.FromNanoseconds(ns)
    return msg


def _policy_step(ep: EpisodeLog, i: int, ns: int) -> Any:
    msg = PolicyStep(
        step=i,
        time=ep.time[i],
        actor_obs=ep.actor_obs[i],
        critic_obs=ep.critic_obs[i],
        action=ep.action[i],
        joint_target=ep.joint_target[i],
        q_ref=ep.q_ref[i],
        qd_ref=ep.qd_ref[i],
        reward=ep.reward[i],
        done=bool(ep.done[i]),
    )
    msg.timestamp.FromNanoseconds(ns)
    msg.command.vx, msg.command.vy, msg.command.wz = ep.command[i]
    msg.velocity.vx, msg.velocity.vy, msg.velocity.wz = ep.velocity[i]
    for term, values in ep.reward_terms.items():
        msg.reward_terms[term] = values[i]
    return msg


def _read(stream: IO[bytes], path: Path) -> EpisodeLog:
    reader = make_reader(stream, validate_crcs=True)
    summary = reader.get_summary()
    if summary is None:
        raise EpisodeFileError(path, "no summary section: the file was truncated or not finished")
    decoders: dict[int, Callable[[bytes], Any]] = {}
    classes: dict[str, type[Message]] = {TOPIC_EPISODE: EpisodeInfo, TOPIC_TF: FrameTransforms}
    classes |= {TOPIC_JOINTS: JointState, TOPIC_STEP: PolicyStep}
    for channel in summary.channels.values():
        if channel.topic not in SCHEMAS:
            continue
        schema = summary.schemas.get(channel.schema_id)
        name = schema.name if schema else None
        want = SCHEMAS[channel.topic]
        if channel.message_encoding != MessageEncoding.Protobuf or name != want:
            found = f"{name} ({channel.message_encoding})"
            raise EpisodeFileError(path, f"{channel.topic} holds {found}, not protobuf {want}")
        decoders[channel.id] = classes[channel.topic].FromString
    messages: dict[str, list[Any]] = {topic: [] for topic in SCHEMAS}
    for _, channel, record in reader.iter_messages(log_time_order=False):
        if record.channel_id in decoders:
            received = messages[channel.topic]
            if channel.topic != TOPIC_EPISODE and record.sequence != len(received):
                raise EpisodeFileError(
                    path, f"{channel.topic}: message {len(received)} has step {record.sequence}"
                )
            received.append(decoders[record.channel_id](record.data))
    if len(messages[TOPIC_EPISODE]) != 1:
        raise EpisodeFileError(path, f"{len(messages[TOPIC_EPISODE])} {TOPIC_EPISODE} messages")
    info = messages[TOPIC_EPISODE][0]
    for topic in (TOPIC_TF, TOPIC_JOINTS, TOPIC_STEP):
        if len(messages[topic]) != info.length:
            raise EpisodeFileError(
                path, f"{topic} has {len(messages[topic])} messages, the episode {info.length}"
            )
    return _episode(path, info, messages[TOPIC_TF], messages[TOPIC_JOINTS], messages[TOPIC_STEP])


def _episode(path: Path, info: Any, tfs: list, joints: list, steps: list) -> EpisodeLog:
    names = tuple(info.joint_names)
    nj = len(names)

    def rows(what: str, values: list, width: int) -> np.ndarray:
        out = np.empty((len(values), width), np.float64)
        for i, v in enumerate(values):
            if len(v) != width:
                raise EpisodeFileError(path, f"step {i}: {what} has {len(v)} values, not {width}")
            out[i] = v
        return out

    for i, js in enumerate(joints):
        if tuple(js.name) != names:
            raise EpisodeFileError(path, f"step {i}: joint names differ from the episode's")
    for i, msg in enumerate(tfs):
        if len(msg.transforms) != 1 or msg.transforms[0].child_frame_id != BASE_FRAME:
            raise EpisodeFileError(path, f"step {i}: {TOPIC_TF} is not one world -> pelvis")
    tf = [m.transforms[0] for m in tfs]
    root = [(t.translation.x, t.translation.y, t.translation.z) for t in tf]
    quat = [(t.rotation.w, t.rotation.x, t.rotation.y, t.rotation.z) for t in tf]
    qpos = np.concatenate(
        [
            rows("position", root, 3),
            rows("rotation", quat, 4),
            rows("joint position", [j.position for j in joints], nj),
        ],
        axis=1,
    )
    qvel = np.concatenate(
        [
            rows("base velocity", [j.base_velocity for j in joints], 6),
            rows("joint velocity", [j.velocity for j in joints], nj),
        ],
        axis=1,
    )
    terms = list(info.reward_terms)
    for i, s in enumerate(steps):
        if s.step != i or set(s.reward_terms) != set(terms):
            raise EpisodeFileError(path, f"step {i}: step index or reward terms do not match")
    try:
        return EpisodeLog(
            name=info.name,
            fps=info.fps,
            joint_names=names,
            time=np.array([s.time for s in steps], np.float64),
            qpos=qpos,
            qvel=qvel,
            joint_torque=rows("effort", [j.effort for j in joints], nj),
            q_ref=rows("q_ref", [s.q_ref for s in steps], nj),
            qd_ref=rows("qd_ref", [s.qd_ref for s in steps], nj),
            command=rows("command", [_planar(s.command) for s in steps], 3),
            velocity=rows("velocity", [_planar(s.velocity) for s in steps], 3),
            actor_obs=rows("actor_obs", [s.actor_obs for s in steps], info.actor_obs_dim),
            critic_obs=rows("critic_obs", [s.critic_obs for s in steps], info.critic_obs_dim),
            action=rows("action", [s.action for s in steps], nj),
            joint_target=rows("joint_target", [s.joint_target for s in steps], nj),
            reward=np.array([s.reward for s in steps], np.float64),
            reward_terms={
                t: np.array([s.reward_terms[t] for s in steps], np.float64) for t in terms
            },
            done=np.array([s.done for s in steps], bool),
            fell=info.fell,
            meta={k: _meta(path, k, v) for k, v in info.meta.items()},
        )
    except EpisodeFileError:
        raise
    except ValueError as e:
        raise EpisodeFileError(path, f"inconsistent episode: {e}") from e


def _planar(v: Any) -> tuple[float, float, float]:
    return (v.vx, v.vy, v.wz)


def _meta(path: Path, key: str, value: Any) -> MetaValue:
    kind = value.WhichOneof("kind")
    if kind is None:
        raise EpisodeFileError(path, f"meta {key!r} has no value")
    return getattr(value, kind)
