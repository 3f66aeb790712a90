"""`bige coach`: the corrected squat, its summary, its video, and personalised FK (tiny bundle)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import data_path

from bige.runtime.bundle import Bundle, BundleError
from bige.runtime.cli import main
from bige.runtime.coach import CoachConfig, coach, joint_distance, personal_fk_params
from bige.runtime.constraints import load_preset
from bige.runtime.motion_io import read_motion
from bige.runtime.objective import Objective
from bige.runtime.search import SearchConfig, search
from bige.runtime.skeleton import read_skeleton
from bige.runtime.video import mp4_video_codec

QUICK = SearchConfig(generations=4, population=12, refine_steps=3)


def test_coach_stays_closer_to_the_athlete_than_generate(tiny_bundle: Path) -> None:
    trial = data_path("trials/opencap-processing_squat/squats1_videoAndMocap.mot")
    motion = read_motion(trial)
    b = Bundle.open(tiny_bundle)
    constraints = load_preset("vasmed_025_035")
    result = coach(motion, constraints, b, config=CoachConfig(per_rep=1, search=QUICK))
    assert len(result.spans) == 5 and result.candidates == 5 + 5      # own codes + look-alikes
    # the chosen candidate is the closest of those meeting every constraint (or of all, if none)
    q = result.corrected.q[None].astype(np.float64)
    distances = joint_distance(q, result.athlete_q, b.skeleton)[0]
    assert result.distance_m == pytest.approx(distances.min(), rel=1e-6)
    assert result.rep == int(distances.argmin())
    assert set(result.before["met"]) == set(result.after["met"])
    # generate's samples, pulled toward the training data, are farther from the athlete
    samples, _ = search(b, Objective(constraints, bank=b.bank), 5, QUICK)
    generated = joint_distance(np.stack([s.q for s in samples]).astype(np.float64), result.athlete_q,
                               b.skeleton)
    assert result.distance_m < generated.min()


def test_coach_cli_writes_everything(tiny_bundle: Path, tmp_path: Path) -> None:
    trial = data_path("trials/addbiomechanics_expert1/squatsAsym1.mot")
    out = tmp_path / "coaching"
    result = CliRunner().invoke(main, ["coach", str(trial), "--bundle", str(tiny_bundle), "--preset",
                                       "deep_symmetric", "--per-rep", "1", "--generations", "3",
                                       "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "left-right asymmetry" in result.output
    report = json.loads((out / "coach.json").read_text())
    assert report["reps"] == 5 and 1 <= report["rep"] <= 5
    assert set(report["after"]["met"]) == {"activation_band", "tilt_band", "depth", "asymmetry"}
    assert any(line.startswith("knee flexion at the bottom") for line in report["changes"])
    assert report["joint_distance_mm"] > 0
    corrected = read_motion(out / "corrected.mot")
    assert corrected.time[0] == pytest.approx(report["rep_start_s"], abs=1e-3)
    assert corrected.time[-1] == pytest.approx(report["rep_end_s"], abs=1e-3)
    assert mp4_video_codec(out / "overlay.mp4") == "avc1"
    assert (out / "overlay.png").stat().st_size > 0
    assert "Coaching for squatsAsym1.mot" in (out / "coach.txt").read_text()


def test_coach_personal_model(tiny_bundle: Path) -> None:
    b = Bundle.open(tiny_bundle)
    subject = read_skeleton(data_path("trials/nimble_subject4/manually_scaled.osim"))
    params = personal_fk_params(b, subject)
    assert params is not None and params.shape == b.pipeline_fk_params.shape
    assert np.abs(params - b.pipeline_fk_params).max() > 0.01      # a different body, same graph
    motion = read_motion(data_path("trials/nimble_subject4/IK/squats1_manual_scaling_ik.mot"))
    result = coach(motion, load_preset("vasmed_025_035"), b, subject, CoachConfig(per_rep=1, search=QUICK))
    assert np.isfinite(result.distance_m)
    other_family = dataclasses.replace(subject, contacts=subject.contacts[:-1])
    with pytest.raises(BundleError, match="not of the bundle's model family"):
        personal_fk_params(b, other_family)


def test_coach_rejects_a_motion_without_reps(tiny_bundle: Path, tmp_path: Path) -> None:
    from bige.runtime.motion_io import write_motion

    motion = read_motion(data_path("trials/opencap-processing_squat/squats1_videoAndMocap.mot"))
    standing = write_motion(motion.between(0.0, 0.3), tmp_path / "standing.mot")
    result = CliRunner().invoke(main, ["coach", str(standing), "--bundle", str(tiny_bundle),
                                       "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and "no squat repetition found" in result.output
    assert not (tmp_path / "out").exists()
