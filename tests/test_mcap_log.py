"""MCAP episode logs: exact round trip, readable without runlab's classes, a schema file that
matches the descriptor, complete-or-absent files, and clear errors for bad input."""

from __future__ import annotations

import re
from dataclasses import fields

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import MCAP0_MAGIC
from mcap_protobuf.decoder import DecoderFactory

from runlab.robot import load_g1
from runlab.sim import proto
from runlab.sim.episode import EpisodeLog
from runlab.sim.mcap_log import (
    EpisodeFileError,
    read_episode,
    read_episodes,
    write_episode,
)

META = {"variant": "residual", "seed": 7, "checkpoint": "model_1500.pt", "schedule": "ramp",
        "randomize": True, "episode": 3, "push_scale": 0.25}  # fmt: skip


@pytest.fixture(scope="module")
def joint_names() -> tuple[str, ...]:
    return load_g1().joint_names


def synthetic_episode(names: tuple[str, ...], n: int = 60, seed: int = 0, **over) -> EpisodeLog:
    rng = np.random.default_rng(seed)
    nj = len(names)
    quat = rng.normal(size=(n, 4))
    qpos = np.concatenate(
        [rng.normal(size=(n, 3)), quat / np.linalg.norm(quat, axis=1, keepdims=True),
         rng.normal(size=(n, nj))], axis=1,
    )  # fmt: skip
    done = np.zeros(n, bool)
    done[-1:] = True
    args = dict(
        name=f"ep{seed:03d}", fps=50.0, joint_names=names, time=np.arange(n) / 50.0,
        qpos=qpos, qvel=rng.normal(size=(n, nj + 6)), joint_torque=rng.normal(size=(n, nj)),
        q_ref=rng.normal(size=(n, nj)), qd_ref=rng.normal(size=(n, nj)),
        command=rng.normal(size=(n, 3)), velocity=rng.normal(size=(n, 3)),
        actor_obs=rng.normal(size=(n, 96)), critic_obs=rng.normal(size=(n, 187)),
        action=rng.normal(size=(n, nj)), joint_target=rng.normal(size=(n, nj)),
        reward=rng.normal(size=n),
        reward_terms={"tracking": rng.normal(size=n), "energy": -rng.random(n),
                      "alive": np.ones(n)}, done=done, fell=True, meta=dict(META),
    )  # fmt: skip
    args.update(over)
    return EpisodeLog(**args)


def assert_same_episode(a: EpisodeLog, b: EpisodeLog) -> None:
    for f in fields(EpisodeLog):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert y.dtype == x.dtype, f.name
            np.testing.assert_array_equal(y, x, err_msg=f.name)
        elif f.name == "reward_terms":
            assert list(y) == list(x)
            for term in x:
                np.testing.assert_array_equal(y[term], x[term], err_msg=term)
        elif f.name == "meta":
            assert y == x and {k: type(v) for k, v in y.items()} == {
                k: type(v) for k, v in x.items()
            }
        else:
            assert y == x, f.name


def test_round_trip_is_exact_and_leaves_no_partial_file(tmp_path, joint_names):
    episode = synthetic_episode(joint_names)
    path = write_episode(tmp_path / "ep.mcap", episode)
    assert_same_episode(episode, read_episode(path))
    assert [p.name for p in tmp_path.iterdir()] == ["ep.mcap"]


def test_empty_episode_round_trips(tmp_path, joint_names):
    episode = synthetic_episode(joint_names, n=0, fell=False)
    assert_same_episode(episode, read_episode(write_episode(tmp_path / "e.mcap", episode)))


def test_a_reader_without_runlab_classes_decodes_the_file(tmp_path, joint_names):
    episode = synthetic_episode(joint_names)
    path = write_episode(tmp_path / "ep.mcap", episode)
    by_topic: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            by_topic.setdefault(channel.topic, []).append((schema.name, message, decoded))
    tf = by_topic["/tf"]
    assert {s for s, _, _ in tf} == {"foxglove.FrameTransforms"} and len(tf) == 60
    transforms = [d.transforms[0] for _, _, d in tf]
    assert {(t.parent_frame_id, t.child_frame_id) for t in transforms} == {("world", "pelvis")}
    xyz = [[t.translation.x, t.translation.y, t.translation.z] for t in transforms]
    wxyz = [[t.rotation.w, t.rotation.x, t.rotation.y, t.rotation.z] for t in transforms]
    np.testing.assert_array_equal(xyz, episode.qpos[:, :3])
    np.testing.assert_array_equal(wxyz, episode.qpos[:, 3:7])
    stamps = np.round(episode.time * 1e9).astype(np.int64)
    np.testing.assert_array_equal([m.log_time for _, m, _ in tf], stamps)
    np.testing.assert_array_equal([t.timestamp.ToNanoseconds() for t in transforms], stamps)

    steps = [d for _, _, d in by_topic["/runlab/step"]]
    assert type(steps[0]) is not proto.PolicyStep  # built from the file's own schema
    assert type(steps[0]).DESCRIPTOR.full_name == "runlab.sim.PolicyStep"
    np.testing.assert_array_equal([list(s.action) for s in steps], episode.action)
    np.testing.assert_array_equal([s.reward_terms["energy"] for s in steps],
                                  episode.reward_terms["energy"])  # fmt: skip
    np.testing.assert_array_equal([[s.command.vx, s.command.vy, s.command.wz] for s in steps],
                                  episode.command)  # fmt: skip
    joints = [d for _, _, d in by_topic["/joint_states"]]
    assert tuple(joints[0].name) == joint_names
    np.testing.assert_array_equal([list(j.effort) for j in joints], episode.joint_torque)
    (info,) = [d for _, _, d in by_topic["/runlab/episode"]]
    assert (info.name, info.length, info.fell, info.meta["seed"].integer) == ("ep000", 60, True, 7)


def test_topics_schemas_chunks_and_compression(tmp_path, joint_names):
    path = write_episode(tmp_path / "ep.mcap", synthetic_episode(joint_names))
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    schemas = {
        c.topic: (summary.schemas[c.schema_id].name, summary.schemas[c.schema_id].encoding)
        for c in summary.channels.values()
    }
    assert schemas == {
        "/runlab/episode": ("runlab.sim.EpisodeInfo", "protobuf"),
        "/tf": ("foxglove.FrameTransforms", "protobuf"),
        "/joint_states": ("runlab.sim.JointState", "protobuf"),
        "/runlab/step": ("runlab.sim.PolicyStep", "protobuf"),
    }
    assert {c.message_encoding for c in summary.channels.values()} == {"protobuf"}
    counts = summary.statistics.channel_message_counts
    counts = {summary.channels[i].topic: n for i, n in counts.items()}
    assert counts == {"/runlab/episode": 1, "/tf": 60, "/joint_states": 60, "/runlab/step": 60}
    assert summary.chunk_indexes and {c.compression for c in summary.chunk_indexes} == {"zstd"}


def _proto_text_fields() -> dict[str, list[tuple[str, str, int]]]:
    text = re.sub(r"//[^\n]*", "", proto.PROTO_PATH.read_text())
    assert re.search(r'^syntax = "proto3";', text, re.M)
    assert re.search(r"^package runlab\.sim;", text, re.M)
    out = {}
    for name, body in re.findall(r"^message (\w+) \{(.*?)^\}", text, re.M | re.S):
        out[name] = [
            (re.sub(r"\s*,\s*", ", ", " ".join(typ.split())), field, int(number))
            for typ, field, number in re.findall(
                r"((?:repeated\s+)?map<[^>]+>|(?:repeated\s+)?[\w.]+)\s+(\w+)\s*=\s*(\d+)\s*;", body
            )
        ]
    return out


def _descriptor_fields() -> dict[str, list[tuple[str, str, int]]]:
    scalar = {v: k for k, v in vars(type(proto.PolicyStep.DESCRIPTOR.fields[0])).items()
              if k.startswith("TYPE_")}  # fmt: skip

    def typename(f) -> str:
        if f.message_type is None:
            return scalar[f.type].removeprefix("TYPE_").lower()
        full = f.message_type.full_name
        return full.removeprefix("runlab.sim.") if full.startswith("runlab.sim.") else full

    out = {}
    for name, msg in proto.PolicyStep.DESCRIPTOR.file.message_types_by_name.items():
        rows = []
        for f in msg.fields:
            if f.message_type is not None and f.message_type.GetOptions().map_entry:
                k, v = (typename(e) for e in f.message_type.fields)
                rows.append((f"map<{k}, {v}>", f.name, f.number))
            else:
                rows.append(
                    (("repeated " if f.is_repeated else "") + typename(f), f.name, f.number)
                )
        out[name] = rows
    return out


def test_proto_file_matches_the_descriptor():
    text, desc = _proto_text_fields(), _descriptor_fields()
    assert list(text) == list(desc) == ["MetaValue", "EpisodeInfo", "JointState", "PlanarVelocity",
                                        "PolicyStep"]  # fmt: skip
    assert text == desc
    file = proto.PolicyStep.DESCRIPTOR.file
    assert file.package == "runlab.sim"
    assert [d.name for d in file.dependencies] == ["google/protobuf/timestamp.proto"]
    assert [o.name for o in file.message_types_by_name["MetaValue"].oneofs] == ["kind"]
    assert all(f.is_packed for f in proto.PolicyStep.DESCRIPTOR.fields if f.type == f.TYPE_DOUBLE
               and f.is_repeated)  # fmt: skip


@pytest.mark.parametrize("keep", [0.5, 0.9, -1])
def test_truncated_file_is_a_clear_error(tmp_path, joint_names, keep):
    data = write_episode(tmp_path / "ep.mcap", synthetic_episode(joint_names)).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * keep) if keep > 0 else keep])
    with pytest.raises(
        EpisodeFileError, match=r"cut\.mcap: truncated MCAP: no closing magic"
    ) as err:
        read_episode(cut)
    assert isinstance(err.value, ValueError)


def test_corrupt_chunk_is_a_clear_error(tmp_path, joint_names):
    data = bytearray(
        write_episode(tmp_path / "ep.mcap", synthetic_episode(joint_names)).read_bytes()
    )
    data[len(data) // 2] ^= 0xFF
    (tmp_path / "flip.mcap").write_bytes(bytes(data))
    with pytest.raises(EpisodeFileError, match=r"flip\.mcap: corrupt or truncated MCAP: crc"):
        read_episode(tmp_path / "flip.mcap")


def test_a_file_of_another_kind_is_a_clear_error(tmp_path, joint_names):
    from mcap_protobuf.writer import Writer

    from runlab.sim.proto import PlanarVelocity

    with open(tmp_path / "other.mcap", "wb") as f, Writer(f) as writer:
        writer.write_message("/runlab/step", PlanarVelocity(vx=1.0), 0, 0)
    with pytest.raises(EpisodeFileError, match=r"/runlab/step holds runlab\.sim\.PlanarVelocity"):
        read_episode(tmp_path / "other.mcap")


def test_non_mcap_and_empty_files_are_clear_errors(tmp_path):
    for name, data in (("notes.mcap", b"hello, not an mcap file\n"), ("empty.mcap", b"")):
        (tmp_path / name).write_bytes(data)
        with pytest.raises(ValueError, match=rf"{name}: not an MCAP file"):
            read_episode(tmp_path / name)
    (tmp_path / "magic.mcap").write_bytes(MCAP0_MAGIC)  # a start and nothing else
    with pytest.raises(EpisodeFileError, match=r"magic\.mcap: corrupt or truncated MCAP"):
        read_episode(tmp_path / "magic.mcap")


def test_a_failed_write_keeps_the_old_file_and_leaves_nothing_behind(tmp_path, joint_names):
    path = write_episode(tmp_path / "ep.mcap", synthetic_episode(joint_names))
    before = path.read_bytes()
    bad = synthetic_episode(joint_names, seed=1, meta={"too_big": 2**70})  # int64 overflows
    with pytest.raises(ValueError):
        write_episode(path, bad)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["ep.mcap"]


def test_read_episodes_is_sorted_and_skips_partial_files(tmp_path, joint_names):
    for seed in (2, 0, 1):
        write_episode(tmp_path / f"ep{seed}.mcap", synthetic_episode(joint_names, n=5, seed=seed))
    (tmp_path / ".ep3.mcap.123.abcd.part").write_bytes(b"half")
    assert [e.name for e in read_episodes(tmp_path)] == ["ep000", "ep001", "ep002"]


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("qpos", np.zeros((60, 35)), r"qpos has shape \(60, 35\), expected \(60, 36\)"),
        ("actor_obs", np.zeros(60), r"actor_obs has shape \(60,\), expected \(60, any\)"),
        ("reward", np.zeros(59), r"reward has shape \(59,\), expected \(60,\)"),
        ("reward_terms", {"energy": np.zeros((60, 1))}, r"reward term 'energy' has shape"),
        ("done", np.zeros(60), r"done must be a \(60,\) bool array"),
        ("meta", {"when": object()}, r"meta 'when' is a object"),
    ],
)
def test_episode_shapes_are_checked(joint_names, field, value, message):
    with pytest.raises(ValueError, match=rf"episode 'ep000': {message}"):
        synthetic_episode(joint_names, **{field: value})


def test_policy_rollout_from_episode(joint_names):
    from runlab.review.rollout_view import PolicyRollout

    episode = synthetic_episode(joint_names)
    roll = PolicyRollout.from_episode(episode)
    assert (roll.name, roll.fps, roll.n_frames) == ("ep000", 50.0, 60)
    np.testing.assert_array_equal(roll.qpos, episode.qpos)
    np.testing.assert_array_equal(roll.reference_joint_pos, episode.q_ref)
    np.testing.assert_array_equal(roll.velocity, episode.velocity)
    assert sorted(roll.rewards) == ["alive", "energy", "total", "tracking"]
    np.testing.assert_array_equal(roll.rewards["total"], episode.reward)
    assert roll.meta == {**META, "fell": True, "steps": 60}


def test_rerun_reads_the_mcap_file_with_its_own_importer(tmp_path, joint_names):
    """Openable in Rerun as it is: ``rerun mcap check`` and ``rerun mcap convert`` take it, and
    the converted recording passes ``rerun rrd verify``."""
    import subprocess

    from runlab.review.verify import rerun_cli, verify_rrd

    path = tmp_path / "episode.mcap"
    write_episode(path, synthetic_episode(joint_names))
    check = subprocess.run(
        [str(rerun_cli()), "mcap", "check", str(path)], capture_output=True, text=True, timeout=120
    )
    assert check.returncode == 0, check.stderr
    for topic in ("/tf", "/joint_states", "/runlab/step", "/runlab/episode"):
        assert re.search(rf"ok\s+\d+\s+\d+\s+{re.escape(topic)}\s", check.stdout), topic
    rrd = tmp_path / "episode.rrd"
    subprocess.run(
        [str(rerun_cli()), "mcap", "convert", str(path), "-o", str(rrd)],
        capture_output=True, text=True, timeout=120, check=True,
    )  # fmt: skip
    verify_rrd(rrd)
