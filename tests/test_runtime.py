"""The CPU runtime on a tiny bundle: checks on open, search, generate, determinism, no torch."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bige.runtime.bundle import Bundle, BundleError
from bige.runtime.cma import CMA, CategoricalSearch
from bige.runtime.constraints import load_preset
from bige.runtime.objective import Objective
from bige.runtime.search import SearchConfig, search


def test_cma_solves_a_quadratic() -> None:
    es = CMA(np.zeros(10), 1.0, seed=1)
    for _ in range(200):
        x = es.ask()
        es.tell(x, ((x - 2.0) ** 2).sum(axis=1))
    np.testing.assert_allclose(es.mean, 2.0, atol=1e-3)


def test_categorical_search_finds_the_codes() -> None:
    target = np.random.default_rng(0).integers(0, 12, 15)
    cs = CategoricalSearch(np.ones((15, 12)), population=24, seed=0)
    for _ in range(150):
        codes = cs.ask()
        cs.tell(codes, (codes != target).sum(axis=1))
    assert (cs.theta.argmax(axis=1) == target).all()


def test_bundle_opens_and_runs(tiny_bundle: Path) -> None:
    b = Bundle.open(tiny_bundle)
    out = b.evaluate(b.codebook[b.bank_codes[:3]])
    assert out["q"].shape == (3, 32, 33) and out["activations"].shape == (3, 32, 80)
    assert out["contacts"].shape == (3, 32, 12, 3)
    # the pipeline's foot points are the numpy FK's
    np.testing.assert_allclose(out["contacts"], b.fk(out["q"].astype(np.float64)).contact_points, atol=2e-5)
    latents = b.encode(out["q"])
    assert latents.shape == (3, 8, 8)
    np.testing.assert_allclose(b.decode_codes(b.bank_codes[:3]), out["q"], atol=1e-4)


@pytest.mark.parametrize("damage, message", [
    (lambda p: (p / "decoder.onnx").write_bytes(b"garbage"), "does not match its sha256"),
    (lambda p: (p / "surrogate.onnx").unlink(), "surrogate.onnx is missing"),
    (lambda p: _edit(p, format_version=99), "bundle format 99"),
    (lambda p: _edit(p, codes=7), "codebook.npy has shape"),
    (lambda p: (p / "manifest.json").unlink(), "not a bige bundle"),
])
def test_bad_bundles_are_refused_in_one_line(tiny_bundle: Path, tmp_path: Path, damage, message) -> None:
    copy = tmp_path / "b"
    shutil.copytree(tiny_bundle, copy)
    damage(copy)
    with pytest.raises(BundleError, match=message) as caught:
        Bundle.open(copy)
    assert "\n" not in str(caught.value)


def _edit(path: Path, **changes: object) -> None:
    manifest = json.loads((path / "manifest.json").read_text())
    manifest.update(changes)
    (path / "manifest.json").write_text(json.dumps(manifest))


def test_search_improves_and_is_deterministic(tiny_bundle: Path) -> None:
    b = Bundle.open(tiny_bundle)
    objective = Objective(load_preset("vasmed_025_035"), bank=b.bank)
    config = SearchConfig(generations=6, population=8, refine_steps=3, refine_dims=4, seed=4)
    first, timing = search(b, objective, 3, config)
    again, _ = search(b, objective, 3, config)
    for a, c in zip(first, again, strict=True):
        np.testing.assert_array_equal(a.q, c.q)
        assert a.trace == c.trace
        assert a.trace[-1] <= a.trace[0] and len(a.trace) == 9
    assert timing["calls"] == 6 + 2 * 3 + 1
    categorical, _ = search(b, objective, 2, SearchConfig(method="categorical", generations=4,
                                                          population=8, refine_steps=1, refine_dims=4))
    assert len(categorical) == 2


def test_generate_command_without_torch(tiny_bundle: Path, tmp_path: Path) -> None:
    code = ("import sys\nfrom bige.runtime.cli import main\n"
            "try:\n    main(sys.argv[1:])\nexcept SystemExit as e:\n    assert e.code == 0, e.code\n"
            "bad = [m for m in ('torch', 'onnx') if m in sys.modules]\nassert not bad, bad\n")
    args = ["generate", "--bundle", str(tiny_bundle), "--n", "2", "--generations", "3", "--seed", "1",
            "--preset", "vasmed_035_045"]
    runs = []
    for out in ("a", "b"):
        run = subprocess.run([sys.executable, "-c", code, *args, "--out", str(tmp_path / out)],
                             capture_output=True, text=True)
        assert run.returncode == 0, run.stderr[-1500:]
        runs.append(json.loads((tmp_path / out / "scores.json").read_text()))
    assert "constraints met" in run.stdout
    a, b = runs
    assert [s["objective"] for s in a["samples"]] == [s["objective"] for s in b["samples"]]
    sample = a["samples"][0]
    assert set(sample) >= {"file", "objective", "terms", "met", "trace", "table3"}
    assert set(sample["table3"]) == {"pelvis_tilt_deg", "asymmetry_deg", "omega_deg_s", "com_vel_m_s",
                                     "com_acc_m_s2", "constraint"}
    from bige.runtime import read_motion

    motion = read_motion(tmp_path / "a" / "sample_000.mot")
    assert motion.n_frames == 32


def test_score_evaluate_presets_info(tiny_bundle: Path, tmp_path: Path) -> None:
    from click.testing import CliRunner
    from conftest import data_path

    from bige.runtime.cli import main

    runner = CliRunner()
    trial = data_path("trials/addbiomechanics_expert1/squats1.mot")
    result = runner.invoke(main, ["score", str(trial), "--bundle", str(tiny_bundle), "--json",
                                  "--preset", "deep_symmetric"])
    assert result.exit_code == 0, result.output
    scored = json.loads(result.output)
    assert len(scored["reps"]) == 5
    assert set(scored["reps"][0]["met"]) == {"activation_band", "tilt_band", "depth", "asymmetry"}
    assert scored["reps"][0]["knee_depth_deg"] > 90

    runner.invoke(main, ["segment", str(trial), "--out", str(tmp_path / "ref")])
    runner.invoke(main, ["generate", "--bundle", str(tiny_bundle), "--n", "3", "--generations", "2",
                         "--out", str(tmp_path / "gen")])
    result = runner.invoke(main, ["evaluate", str(tmp_path / "gen"), "--reference", str(tmp_path / "ref"),
                                  "--bundle", str(tiny_bundle), "--json", "--variant", "paper"])
    assert result.exit_code == 0, result.output
    table = json.loads(result.output)
    assert list(table) == ["fidelity", "diversity", "penetration_cm", "floating_cm", "sliding_m_s",
                           "pelvis_tilt_deg", "asymmetry_deg", "omega_deg_s", "com_vel_m_s",
                           "com_acc_m_s2", "constraint"]
    assert all(set(v) == {"mean", "std"} for v in table.values())

    result = runner.invoke(main, ["presets"])
    assert result.exit_code == 0 and "vasmed_035_045" in result.output
    result = runner.invoke(main, ["info", str(tiny_bundle)])
    assert result.exit_code == 0 and "pipeline.onnx" in result.output
    result = runner.invoke(main, ["generate", "--bundle", str(tmp_path), "--out", str(tmp_path / "x")])
    assert result.exit_code == 2 and "not a bige bundle" in result.output
    result = runner.invoke(main, ["generate", "--bundle", str(tiny_bundle), "--preset", "nope",
                                  "--out", str(tmp_path / "x")])
    assert result.exit_code == 2 and "unknown preset" in result.output


def test_embedded_default_bundle() -> None:
    """The bundle shipped inside the package (scripts/build_default_bundle.sh made it)."""
    from bige.runtime.bundle import default_bundle_path

    b = Bundle.open()
    assert b.frames == 100 and b.tokens == 25
    assert b.manifest["training_data"]["holdout"] == ["nimble_subject4"]
    assert b.manifest["training_data"]["activation_source"]["muscle_physiology"] is False
    size = sum(p.stat().st_size for p in default_bundle_path().iterdir())
    assert size <= 20e6
    out = b.evaluate(b.codebook[b.bank_codes[:2]])
    assert np.isfinite(out["activations"]).all() and (out["activations"] <= 1).all()


def test_export_parity_on_held_out_reps(tiny_bundle: Path) -> None:
    """ONNX against torch on the held-out subject's reps: decoder/encoder within 1e-4
    (normalised units), activations within 1e-4, foot points within 1e-5 m."""
    import torch

    from bige.training.dataset import load_dataset
    from bige.training.train_surrogate import load_surrogate
    from bige.training.train_vqvae import load_vqvae

    root = tiny_bundle.parent
    vqvae, norm, _ = load_vqvae(root / "models" / "vqvae.pt")
    surrogate, _ = load_surrogate(root / "models" / "surrogate.pt")
    data = load_dataset(root / "dataset")
    q = data.arrays["q"][data.select("test")]
    x = norm.apply(q)
    b = Bundle.open(tiny_bundle)
    with torch.no_grad():
        latents = vqvae.encode(torch.tensor(x)).numpy()
        decoded = vqvae.decode_latents(torch.tensor(latents)).numpy()
        codes = vqvae.quantise(torch.tensor(latents)).numpy()
        from_codes = vqvae.decode_indices(torch.tensor(codes)).numpy()
        activations = surrogate(torch.tensor(x)).numpy()
    assert np.abs(b.encode(q) - latents).max() <= 1e-4
    assert np.abs(b.decode_latents(latents)[0] - decoded).max() <= 1e-4
    assert np.abs(b.normalise(b.decode_codes(codes)) - from_codes).max() <= 1e-4
    assert np.abs(b.activations(x) - activations).max() <= 1e-4
    np.testing.assert_array_equal(b.nearest_codes(latents), codes)
    out = b.evaluate(latents)
    feet = b.fk(out["q"].astype(np.float64)).contact_points
    assert np.abs(out["contacts"] - feet).max() <= 1e-5


def test_generated_files_open_in_opensim(tiny_bundle: Path, tmp_path: Path) -> None:
    """What `bige generate` writes is read by OpenSim itself, every column names a coordinate or a
    muscle of LaiUhlrich2022, and the model posed from the file puts its bodies where bige's FK
    does."""
    opensim = pytest.importorskip("opensim", reason="the opensim extra is not installed")
    from conftest import data_path

    from bige.runtime import read_motion
    from bige.runtime.cli import main
    from bige.runtime.kinematics import forward_kinematics
    from bige.runtime.skeleton import read_skeleton

    model_path = data_path("models/LaiUhlrich2022.osim")
    out = tmp_path / "gen"
    with pytest.raises(SystemExit) as done:
        main(["generate", "--bundle", str(tiny_bundle), "--n", "2", "--generations", "2",
              "--preset", "vasmed_025_035", "--out", str(out)])
    assert done.value.code == 0
    model = opensim.Model(str(model_path))
    state = model.initSystem()
    coordinates = model.getCoordinateSet()
    skeleton = read_skeleton(model_path)
    for mot in sorted(out.glob("sample_*.mot")):
        table = opensim.TimeSeriesTable(str(mot))
        labels = list(table.getColumnLabels())
        assert table.getTableMetaDataAsString("inDegrees") == "yes"
        assert sorted(labels) == sorted(coordinates.get(i).getName() for i in range(coordinates.getSize()))
        values = table.getMatrix().to_numpy()
        motion = read_motion(mot)
        pose = forward_kinematics(skeleton, motion.q)
        for frame in (0, len(values) // 2):
            for k, label in enumerate(labels):
                coordinate = coordinates.get(label)
                radians = coordinate.getMotionType() == 1 and not label.endswith("_beta")
                value = np.radians(values[frame, k]) if radians else values[frame, k]
                coordinate.setValue(state, float(value), False)
            model.realizePosition(state)
            for b, name in enumerate(skeleton.body_names):
                if name == "ground":
                    continue
                where = model.getBodySet().get(name).getPositionInGround(state).to_numpy()
                np.testing.assert_allclose(where, pose.body_positions[frame, b], atol=1e-5)
        activations = opensim.TimeSeriesTable(str(out / f"{mot.stem}_activations.sto"))
        muscles = model.getMuscles()
        names = [label.removesuffix("/activation") for label in activations.getColumnLabels()]
        assert len(names) == muscles.getSize() == 80
        assert all(muscles.contains(name) for name in names)
        assert activations.getNumRows() == table.getNumRows()
