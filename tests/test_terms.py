"""The guidance terms: hand-checked values, numpy/torch parity, constraints files and presets."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bige.runtime import terms as T
from bige.runtime.constraints import TABLE3_WEIGHTS, load_constraints, load_preset, presets
from bige.runtime.coordinates import INDEX, MUSCLES
from bige.runtime.errors import BigeError
from bige.runtime.objective import Candidates, Objective


def batch(b: int = 4, t: int = 20, seed: int = 0) -> Candidates:
    rng = np.random.default_rng(seed)
    q = rng.normal(scale=0.2, size=(b, t, 33))
    contacts = rng.normal(scale=0.05, size=(b, t, 12, 3))
    activations = rng.uniform(0.0, 0.6, size=(b, t, 80))
    latents = rng.normal(size=(b, 5, 8))
    return Candidates(q, contacts, activations, latents)


def test_values_by_hand() -> None:
    q = np.zeros((1, 5, 33))
    q[0, :, INDEX["knee_angle_l"]] = np.radians(4.0)          # 4 degrees left-right, 1/3 of pairs
    assert T.asymmetry(q)[0] == pytest.approx(16.0 / 3)
    q[0, :, INDEX["pelvis_tx"]] = [0.0, 0.1, 0.2, 0.3, 0.4]   # 0.1 m per frame, no acceleration
    assert T.com_velocity(q)[0] == pytest.approx(0.01)
    assert T.com_acceleration(q)[0] == pytest.approx(0.0, abs=1e-15)
    a = np.zeros((1, 5, 80))
    a[0, 2, MUSCLES.index("vasmed_r")] = 0.5
    a[0, 3, MUSCLES.index("vasmed_l")] = 0.1
    # right 0.05 above the band, left 0.15 below: mean hinge 0.1
    assert T.muscle_activation(a, (0.25, 0.45))[0] == pytest.approx(0.1)
    q[0, 2, INDEX["pelvis_tilt"]] = np.radians(-40.0)        # the frame of peak activation
    assert T.pelvis_tilt_at_peak_deg(q, a)[0] == pytest.approx(-40.0)
    assert T.tilt(q, a, (-35.0, -15.0))[0] == pytest.approx(25.0)
    contacts = np.zeros((1, 3, 2, 3))
    contacts[0, :, 0, 1] = -0.01                               # point 0 is the lowest
    contacts[0, :, 0, 0] = [0.0, 0.02, 0.02]                   # slides 2 cm, then stops
    assert T.sliding(contacts)[0] == pytest.approx((0.02**2 + 0.0) / 2)
    # likeness: 0 to itself; a 0.1 rad knee change on all frames is 0.1 * SEGMENT_M metres on 1 of 33
    target = np.stack([np.zeros((5, 33)), np.full((5, 33), 3.0)])
    moved = np.zeros((2, 5, 33))
    moved[1, :, INDEX["knee_angle_r"]] = 0.1
    assert T.likeness(moved, target) == pytest.approx([0.0, (0.1 * T.SEGMENT_M) ** 2 / 33])


def test_numpy_and_torch_give_the_same_terms() -> None:
    torch = pytest.importorskip("torch", reason="the train extra (torch) is not installed")
    c = batch()
    rng = np.random.default_rng(1)
    objective = Objective(load_preset("deep_symmetric"), bank=rng.normal(size=(7, 5, 8)),
                          target=rng.normal(size=(3, 20, 33)), likeness_weight=10.0)
    ours = objective.terms(c)
    as_torch = Candidates(*(torch.tensor(v) for v in (c.q, c.contacts, c.activations, c.latents)))
    objective_t = Objective(objective.constraints, bank=torch.tensor(objective.bank),
                            target=torch.tensor(objective.target), likeness_weight=10.0)
    theirs = objective_t.terms(as_torch)
    assert set(ours) == set(theirs) and {"proximity", "depth", "likeness"} <= set(ours)
    for name in ours:
        np.testing.assert_allclose(theirs[name].numpy(), ours[name], rtol=1e-12, err_msg=name)
    np.testing.assert_allclose(objective_t(as_torch).numpy(), objective(c), rtol=1e-12)
    q = as_torch.q.clone().requires_grad_(True)
    objective_t(Candidates(q, as_torch.contacts, as_torch.activations, as_torch.latents)).sum().backward()
    assert torch.isfinite(q.grad).all() and q.grad.abs().sum() > 0


def test_presets_ship_the_paper_bands() -> None:
    found = presets()
    bands = {c.activation_band for c in found.values()}
    assert {(0.15, 0.25), (0.25, 0.35), (0.35, 0.45)} <= bands
    assert "deep_symmetric" in found and found["deep_symmetric"].depth_min_deg == 100.0
    band = found["vasmed_025_035"]
    changed = {"muscle_activation", "angular_velocity"}        # each explained in the preset file
    assert {k: v for k, v in band.weights.items() if k not in changed} == {
        k: v for k, v in TABLE3_WEIGHTS.items() if k not in changed}
    assert band.weights["angular_velocity"] == 0.0 and band.tilt_band_deg == (-40.0, -27.0)
    with pytest.raises(BigeError, match="unknown preset 'nope'; available: deep_symmetric"):
        load_preset("nope")


@pytest.mark.parametrize("text, problem", [
    ("[weights]\nspeed = 1\n", "unknown term"),
    ("[activation]\nband = [0.4, 0.2]\n", "low < high"),
    ("[activation]\nmuscle = 'biceps'\n", "not one of the model's muscles"),
    ("[weights]\ntilt = -1\n", "cannot be negative"),
    ("[colour]\nx = 1\n", "unknown section"),
    ("[weights\n", "not valid TOML"),
])
def test_bad_constraints_files(tmp_path: Path, text: str, problem: str) -> None:
    path = tmp_path / "c.toml"
    path.write_text(text)
    with pytest.raises(BigeError, match=problem) as caught:
        load_constraints(path)
    assert str(path) in str(caught.value)


def test_met_checks() -> None:
    c = batch(b=2)
    a = np.full_like(c.activations, 0.05)
    a[0, 5, MUSCLES.index("vasmed_r")] = a[0, 6, MUSCLES.index("vasmed_l")] = 0.3
    met = Objective(load_preset("vasmed_025_035")).met(Candidates(c.q, c.contacts, a))
    assert met["activation_band"].tolist() == [True, False]
