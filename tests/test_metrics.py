"""Tables 2 and 3 metrics on real reps: self-consistency, variants, plausible ranges."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import data_path

from bige.runtime.metrics import KEYS, MotionSet, evaluate
from bige.runtime.skeleton import default_skeleton
from bige.training.dataset import DatasetConfig, build_dataset, load_dataset


def motion_set(q: np.ndarray, duration: np.ndarray, activations: np.ndarray) -> MotionSet:
    return MotionSet.from_kinematics(q, duration, activations, default_skeleton())


@pytest.fixture(scope="module")
def sets(tmp_path_factory: pytest.TempPathFactory) -> tuple[MotionSet, MotionSet]:
    out = tmp_path_factory.mktemp("ds")
    trials = data_path("trials")
    build_dataset([trials / "addbiomechanics_expert1", trials / "nimble_subject4"], out,
                  DatasetConfig(holdout=("nimble_subject4",), activities=("squat",)))
    data = load_dataset(out)
    rng = np.random.default_rng(0)
    # stand-in activations that peak with knee flexion (the tests need a peak frame)
    knee = data.arrays["q"][..., 9]
    act = np.clip(0.05 + 0.4 * knee[..., None] / 2.0 + 0.01 * rng.random((len(knee), 1, 80)), 0, 1)
    split = data.arrays["split"]
    make = lambda m: motion_set(data.arrays["q"][m], data.arrays["duration"][m], act[m])  # noqa: E731
    return make(split == "test"), make((split == "train") & ~data.arrays["mirrored"])


def test_reference_against_itself(sets: tuple[MotionSet, MotionSet]) -> None:
    ref, _ = sets
    for variant in ("paper", "corrected"):
        table = evaluate(ref, ref, variant, (0.25, 0.35))
        assert list(table) == list(KEYS)
        assert table["fidelity"]["mean"] == pytest.approx(0.0, abs=1e-9)
        assert all(np.isfinite(v["mean"]) and np.isfinite(v["std"]) for v in table.values())


def test_real_squats_have_plausible_table3(sets: tuple[MotionSet, MotionSet]) -> None:
    ref, other = sets
    table = evaluate(other, ref, "corrected", (0.25, 0.35))
    assert 0.5 < table["asymmetry_deg"]["mean"] < 15
    assert 20 < table["omega_deg_s"]["mean"] < 250
    assert 0.05 < table["com_vel_m_s"]["mean"] < 1.5
    assert table["fidelity"]["mean"] > 0 and table["diversity"]["mean"] > 0
    assert table["penetration_cm"]["mean"] < 5 and table["floating_cm"]["mean"] < 10


def test_variants_differ_where_the_paper_is_wrong(sets: tuple[MotionSet, MotionSet]) -> None:
    ref, other = sets
    paper = evaluate(other, ref, "paper", (0.25, 0.35))
    corrected = evaluate(other, ref, "corrected", (0.25, 0.35))
    # 60 fps assumed vs ~58 fps true, pooled vs per-DOF fidelity, within- vs across-sample diversity
    assert paper["omega_deg_s"]["mean"] != pytest.approx(corrected["omega_deg_s"]["mean"], rel=1e-3)
    assert paper["fidelity"]["mean"] != pytest.approx(corrected["fidelity"]["mean"], rel=1e-3)
    assert 0 < paper["diversity"]["mean"] <= np.log(10)


def test_a_frozen_motion_has_no_velocity(sets: tuple[MotionSet, MotionSet]) -> None:
    ref, _ = sets
    still = np.repeat(ref.q[:, :1], ref.q.shape[1], axis=1)
    frozen = motion_set(still, ref.duration, ref.activations)
    table = evaluate(frozen, ref, "corrected", (0.25, 0.35))
    assert table["omega_deg_s"]["mean"] == 0 and table["com_vel_m_s"]["mean"] == 0
    assert table["sliding_m_s"]["mean"] == 0
