"""OpenCap session folders and the dataset builder."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import dialects
import numpy as np
import pytest
from conftest import data_path

from bige.runtime import MUSCLES, read_motion
from bige.runtime.coordinates import mirror_coordinates
from bige.runtime.errors import BigeError
from bige.runtime.opencap import load_session
from bige.runtime.segment import find_reps
from bige.training.dataset import DatasetConfig, activity_of, build_dataset, load_dataset


def make_session(root: Path, layout: str = "Kinematics", with_dynamics: bool = True) -> Path:
    """An OpenCap session folder built from shared files, with muscle-driven results for the
    first two reps (left-side-first coordinates in degrees plus 80 activation columns)."""
    trial = data_path("trials/addbiomechanics_expert1/squats1.mot")
    kin = root / "OpenSimData" / layout
    kin.mkdir(parents=True)
    shutil.copy(trial, kin / "squats1.mot")
    shutil.copy(data_path("trials/addbiomechanics_expert1/walking1.mot"), kin / "walking1.mot")
    (root / "OpenSimData" / "Model").mkdir()
    shutil.copy(data_path("trials/addbiomechanics_expert1/hand_scaled.osim"),
                root / "OpenSimData" / "Model" / "LaiUhlrich2022_scaled.osim")
    meta = "sessionMetadata.yaml" if layout == "Kinematics" else "metadata.yaml"
    (root / meta).write_text("subjectID: expert1\nheight_m: 1.81\nmass_kg: 79.5\ngender_mf: m\n"
                             "checkerBoard:\n  squareSideLength_mm: 35\n")
    if with_dynamics:
        motion = read_motion(trial)
        for number, rep in enumerate(find_reps(motion)[:2], start=1):
            part = motion.between(rep.start - 0.05, rep.end + 0.05)
            knee = part.coordinate("knee_angle_r")
            extras = {f"{m}/activation": 0.05 + 0.4 * knee / knee.max() * (i + 1) / 80
                      for i, m in enumerate(MUSCLES)}
            folder = root / "OpenSimData" / "Dynamics" / f"squats1_{number}"
            folder.mkdir(parents=True)
            dialects.write(part.with_(extras=extras),
                           folder / f"kinematics_activations_squats1_{number}.mot",
                           order=dialects.LEFT_FIRST, with_beta=False)
    return root


def test_load_opencap_session(tmp_path: Path) -> None:
    session = load_session(make_session(tmp_path / "s"))
    assert session.subject == "expert1"
    assert set(session.trials) == {"squats1", "walking1"}
    assert session.model is not None and session.model.suffix == ".osim"
    assert session.info.height_m == 1.81 and session.info.mass_kg == 79.5 and session.info.sex == "m"
    assert [p.parent.name for p in session.dynamics["squats1"]] == ["squats1_1", "squats1_2"]
    dyn = read_motion(session.dynamics["squats1"][0])  # left-first, degrees: read in model order
    assert len(dyn.extras) == 80


def test_older_session_layout(tmp_path: Path) -> None:
    session = load_session(make_session(tmp_path / "old", layout="IK", with_dynamics=False))
    assert set(session.trials) == {"squats1", "walking1"} and session.dynamics == {}


def test_bad_session_metadata(tmp_path: Path) -> None:
    root = make_session(tmp_path / "s", with_dynamics=False)
    (root / "sessionMetadata.yaml").write_text("mass_kg: heavy\n")
    with pytest.raises(BigeError, match="mass_kg is not a number"):
        load_session(root)
    with pytest.raises(BigeError, match="no .mot trials"):
        load_session(tmp_path)


def test_activity_from_trial_name() -> None:
    assert activity_of("squats1") == activity_of("squatsAsym1_ik") == "squat"
    assert activity_of("STSweakLegs1") == "sts" and activity_of("walking1") is None
    assert activity_of("DJ1") is None


def test_dataset_imports_opencap_activations(tmp_path: Path) -> None:
    session = make_session(tmp_path / "s")
    manifest = build_dataset([session], tmp_path / "ds", DatasetConfig(n_frames=64, holdout=()))
    data = load_dataset(tmp_path / "ds")
    assert manifest["n_reps"] == 10  # 5 reps + 5 mirrored, walking skipped
    assert data.arrays["q"].shape == (10, 64, 33)
    has = data.arrays["has_activations"]
    assert has.sum() == 4  # reps 1 and 2, and their mirrors
    first = data.arrays["activations"][0]
    assert first.shape == (64, 80) and np.isfinite(first).all() and first.max() <= 0.46
    assert np.isnan(data.arrays["activations"][~has]).all()
    assert manifest["activation_source"] == "opencap muscle-driven"


def test_shared_dataset_split_mirror_and_determinism(tmp_path: Path) -> None:
    trials = data_path("trials")
    sources = [trials / "addbiomechanics_expert1", trials / "nimble_subject4",
               trials / "opencap-processing_squat"]
    config = DatasetConfig(holdout=("nimble_subject4",))
    first = build_dataset(sources, tmp_path / "a", config)
    second = build_dataset(sources, tmp_path / "b", config)
    assert first == second  # same manifest, same content hash
    a, b = load_dataset(tmp_path / "a"), load_dataset(tmp_path / "b")
    for key in a.arrays:
        np.testing.assert_array_equal(a.arrays[key], b.arrays[key])

    arrays = a.arrays
    originals = ~arrays["mirrored"]
    squats = originals & (arrays["activity"] == "squat")
    assert squats.sum() == 25, "25 real squat reps: 3 subjects, one IK version per recording"
    assert (originals & (arrays["activity"] == "sts")).sum() == 16
    assert set(arrays["subject"][arrays["split"] == "test"]) == {"nimble_subject4"}
    assert not set(arrays["subject"][arrays["split"] == "train"]) & {"nimble_subject4"}
    assert not arrays["mirrored"][arrays["split"] == "test"].any()
    assert arrays["q"].shape[1:] == (100, 33) and np.isfinite(arrays["q"]).all()
    assert (arrays["duration"] > 0.8).all() and (arrays["duration"] < 4).all()
    # canonical place: every rep starts at pelvis_tx = pelvis_tz = 0, the lab offset kept aside
    np.testing.assert_array_equal(arrays["q"][:, 0, [3, 5]], 0.0)
    assert np.abs(arrays["origin"]).max() > 0.1

    # every mirrored copy follows its original, and mirroring it back gives the original
    for i in np.flatnonzero(arrays["mirrored"]):
        np.testing.assert_array_equal(mirror_coordinates(arrays["q"][i]), arrays["q"][i - 1])
    manifest = json.loads((tmp_path / "a" / "manifest.json").read_text())
    assert manifest["subjects"]["nimble_subject4"]["model"].endswith("manually_scaled.osim")
    kept = {r["source"].rsplit("/", 1)[-1] for r in manifest["reps"] if "nimble" in r["source"]}
    assert kept == {"squats1_manual_scaling_ik.mot", "squatsAsym1_manual_scaling_ik.mot"}
