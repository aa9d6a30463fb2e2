"""BVH rigs from the wild: names, namespaces, units, up axes and rest poses found, not tabled.

Project-made files of one AMASS fixture in three naming families (Mixamo with its namespace in
centimetres, Biovision/MocapBank without toes in inches with an A-pose rest, CMU with its hip
helper joints in ASF units and z up) must read back as the AMASS joints; a rig nobody names gets
one line; a mapping file names it; and the two real rigs of bvhtoolbox 0.1.3 retarget cleanly.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from bvh_rigs import BIOVISION, CMU, MIXAMO, write_rig_bvh
from data_fetch import cached_test_data

from runlab.config import ConfigError
from runlab.datasets.store import ClipStore
from runlab.paths import body_models_dir, fixtures_dir
from runlab.pipeline.errors import MotionFileError
from runlab.pipeline.retarget.batch import run_retarget
from runlab.pipeline.retarget.config import load_retarget_config
from runlab.pipeline.sources.amass import read_amass
from runlab.pipeline.sources.body_model import BodyModel
from runlab.pipeline.sources.formats.bvh import read_bvh
from runlab.pipeline.sources.formats.bvh_rig import load_mapping, side_and_stem
from runlab.pipeline.sources.human_amass import skeleton_motion

FRAMES = 150


@pytest.fixture(scope="module")
def rigs(tmp_path_factory, small_data):
    """The three styles of one walk, and the walk as the AMASS reader gives it."""
    (src,) = fixtures_dir(small_data).rglob("walk_1p3_poses.npz")
    m = read_amass(src)
    model = BodyModel.load(body_models_dir(small_data), "smplh", m.gender, m.betas.shape[0])
    rest = model.rest_joints(m.betas)
    folder = tmp_path_factory.mktemp("rigs")
    for style in (MIXAMO, BIOVISION, CMU):
        write_rig_bvh(src, folder / f"{style.name}_walk.bvh", FRAMES, rest, style)
    return folder, skeleton_motion(m, model)


@pytest.mark.parametrize(
    ("style", "unit", "up", "rest"),
    [(MIXAMO, "cm", "+y", "T-pose"), (BIOVISION, "inch", "+y", "A-pose"),
     (CMU, "CMU ASF unit (0.45 inch)", "+z", "T-pose")],
)  # fmt: skip
def test_each_family_reads_back_as_the_amass_joints(rigs, style, unit, up, rest):
    folder, amass = rigs
    human = read_bvh(folder / f"{style.name}_walk.bvh")
    rig = human.meta["rig"]
    assert rig["rig"] == style.name and rig["unit"] == unit and rig["up_axis"] == up
    assert rig["rest_pose"].startswith(rest) and rig["prefix"] == style.prefix
    assert len(rig["mapped"]) == 22  # every SMPL body joint, toes from End Sites included
    for joint in rig["mapped"]:
        got = human.positions[:, human.index(joint)]
        want = amass.positions[:FRAMES, amass.index(joint)]
        np.testing.assert_allclose(got, want, atol=1e-5, err_msg=joint)


def test_three_rigs_retarget_with_their_own_scale_fit_and_the_summary_says_how(
    rigs, tmp_path, small_data
):
    folder, _ = rigs
    summary = run_retarget(folder, tmp_path / "store", load_retarget_config(),
                           body_models_dir(small_data), True, progress=False)  # fmt: skip
    assert summary["counts"]["retargeted"] == 3, summary["failed"]
    rows = {r["clip_id"]: r for r in ClipStore(tmp_path / "store").clips().to_pylist()}
    for row in rows.values():
        assert row["q_keypoint_error_feet_pelvis_mm"] < 30
        assert row["q_penetration_pct"] == 0.0 and row["q_joint_jump_rad"] < 0.3
    # one folder, three skeletons: three subjects, so no rig is scaled by another's fit
    assert len({r["subject"] for r in rows.values()}) == 3
    told = {c["clip_id"]: json.loads(c["source_skeleton"]) for c in summary["clips"]}
    assert told["biovision_walk"]["unit"] == "inch"
    assert told["biovision_walk"]["rest_pose"].startswith("A-pose")
    assert told["mixamo_walk"]["mapped"]["left_hip"] == "mixamorig:LeftUpLeg"
    from rich.console import Console

    from runlab.pipeline.retarget.stage import render

    console = Console(record=True, width=250)
    console.print(render({**summary, "targets": []}))
    text = console.export_text()
    assert "BVH skeletons as read" in text and "mixamorig:" in text and "A-pose" in text


def _renamed(path: Path, out: Path, names: dict[str, str]) -> Path:
    text = path.read_text()
    for old, new in names.items():
        for kind in ("JOINT", "ROOT"):
            text = text.replace(f"{kind} {old}\n", f"{kind} {new}\n")
    out.write_text(text)
    return out


FRENCH = {"Hips": "Bassin", "LeftFoot": "ChevilleG", "RightFoot": "ChevilleD",
          "LeftHand": "PoignetG", "RightHand": "PoignetD"}  # fmt: skip


def test_an_unknown_rig_gets_one_line_and_the_batch_goes_on(rigs, tmp_path, small_data):
    folder, _ = rigs
    src = tmp_path / "src"
    src.mkdir()
    (src / "cmu_walk.bvh").write_text((folder / "cmu_walk.bvh").read_text())
    bad = _renamed(folder / "cmu_walk.bvh", src / "odd_walk.bvh", FRENCH)
    with pytest.raises(MotionFileError) as err:
        read_bvh(bad)
    line = str(err.value)
    assert "\n" not in line and "odd_walk.bvh: BVH skeleton not mapped" in line
    assert "'left_ankle', 'right_ankle']" in line and "--bvh-map" in line
    summary = run_retarget(src, tmp_path / "store", load_retarget_config(),
                           body_models_dir(small_data), True, progress=False)  # fmt: skip
    assert summary["counts"]["retargeted"] == 1 and summary["counts"]["failed"] == 1
    assert "could not find" in summary["failed"][0]["error"]


def test_a_mapping_file_names_a_rig_and_is_checked_before_any_work(rigs, tmp_path, small_data):
    folder, amass = rigs
    src = tmp_path / "src"
    src.mkdir()
    odd = _renamed(folder / "cmu_walk.bvh", src / "odd_walk.bvh", FRENCH)
    mapping = tmp_path / "rig.toml"
    mapping.write_text('[names]\nChevilleG = "left_ankle"\nChevilleD = "right_ankle"\n'
                       'PoignetG = "left_wrist"\nPoignetD = "right_wrist"\n')  # fmt: skip
    human = read_bvh(odd, load_mapping(mapping))
    assert human.meta["rig"]["rig"].startswith(f"mapping file {mapping}")
    wrist = amass.positions[:FRAMES, amass.index("left_wrist")]
    np.testing.assert_allclose(human.positions[:, human.index("left_wrist")], wrist, atol=1e-5)
    summary = run_retarget(src, tmp_path / "store", load_retarget_config(),
                           body_models_dir(small_data), True, progress=False,
                           bvh_map=load_mapping(mapping))  # fmt: skip
    assert summary["counts"]["retargeted"] == 1, summary["failed"]
    for body, message in [
        ('[names]\nChevilleG = "left_heel"\n', "are not body joints"),
        ("unit_to_m = -1\n", "must be positive"),
        ('up_axis = "w"\n', "is not one of"),
        ("scale = 2\n", "unknown keys"),
    ]:
        mapping.write_text(body)
        with pytest.raises(ConfigError, match=message):
            load_mapping(mapping)
    with pytest.raises(ConfigError, match="does not exist"):
        load_mapping(tmp_path / "none.toml")


@pytest.mark.parametrize(
    ("name", "side", "stem"),
    [("mixamorig:LeftUpLeg", "left", "upleg"), ("LHipJoint", "left", "hipjoint"),
     ("RightToeBase", "right", "toebase"), ("l_knee", "left", "knee"), ("Knee_R", "right", "knee"),
     ("thigh.l", "left", "thigh"), ("LowerBack", None, "lowerback"), ("Hips", None, "hips"),
     ("Armature|Spine2", None, "spine2")],
)  # fmt: skip
def test_side_tokens_and_namespaces(name, side, stem):
    assert side_and_stem(name) == (side, stem)


def test_the_real_rigs_of_bvhtoolbox_retarget_with_default_settings(tmp_path, small_data):
    real = cached_test_data() / "bvh"
    if not (real / "test_freebvh.bvh").is_file():
        pytest.skip(f"real BVH files not fetched: run `make test-data` (looked in {real})")
    summary = run_retarget(real, tmp_path / "store", load_retarget_config(),
                           body_models_dir(small_data), True, progress=False)  # fmt: skip
    assert summary["counts"]["retargeted"] == 2, summary["failed"]
    told = {c["clip_id"]: json.loads(c["source_skeleton"]) for c in summary["clips"]}
    assert (
        told["test_freebvh"]["rig"] == "mixamo" and told["test_freebvh"]["prefix"] == "mixamorig:"
    )
    assert told["test_mocapbank"]["rig"] == "biovision"
    assert told["test_mocapbank"]["mapped"]["left_foot"] == "LeftAnkle_end"  # no toe joint
    for rig in told.values():
        assert rig["unit"] == "cm" and rig["up_axis"] == "+y"
    rows = ClipStore(tmp_path / "store").clips().to_pylist()
    for row in rows:
        assert row["q_penetration_pct"] == 0.0  # feet on the floor
        assert row["q_joint_jump_rad"] < 0.3  # no joint flips
        assert row["q_keypoint_error_feet_pelvis_mm"] < 30
