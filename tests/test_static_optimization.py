"""OpenSim static optimisation (opensim extra): the worked example, and the resumable step."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import data_path

from bige.runtime import MUSCLES, read_motion, read_table
from bige.runtime.skeleton import default_skeleton
from bige.training.grf import GroundForces, estimate_grf

pytest.importorskip("opensim", reason="the opensim extra is not installed")
from bige.training.static_optimization import static_optimization  # noqa: E402

EXAMPLE = "reference/static_optimization_synthetic_squat"


def test_reproduces_the_worked_example_near_the_bottom() -> None:
    """The example was made with OpenSim's default muscle physiology; 16 frames around the bottom
    of the squat keep the test short (about 5 s)."""
    motion = read_motion(data_path(f"{EXAMPLE}/squat_synthetic.mot"))
    forces = estimate_grf(motion, default_skeleton())
    frames = slice(52, 68)
    part = motion.between(motion.time[frames][0], motion.time[frames][-1])
    at = np.isin(motion.time, part.time)
    result = static_optimization(
        part, data_path("models/LaiUhlrich2022.osim"),
        GroundForces(part.time, forces.force[at], forces.point[at], forces.torque[at]),
        use_muscle_physiology=True)
    reference = read_table(data_path(f"{EXAMPLE}/squat_StaticOptimization_activation.sto"))
    vasmed = MUSCLES.index("vasmed_r")
    # the example's time column is rounded to 6 digits: compare at our frames by interpolation
    theirs = np.interp(result.time, reference.data[:, 0], reference.column("vasmed_r"))
    assert len(result.time) == 16
    np.testing.assert_allclose(result.activations[:, vasmed], theirs, atol=0.1)
    assert result.activations[:, vasmed].max() > 0.4          # the vasti work at the bottom
    # away from the clip's ends (OpenSim's coordinate filter has edge effects on 16 frames, which
    # is why the activation step pads every rep) the GRF estimate leaves small pelvis residuals
    inner = max(np.abs(result.residuals[c][4:-4]).max() for c in ("pelvis_tx", "pelvis_ty", "pelvis_tz"))
    assert inner < 0.05 * default_skeleton().total_mass * 9.81
    off = static_optimization(part, data_path("models/LaiUhlrich2022.osim"),
                              GroundForces(part.time, forces.force[at], forces.point[at],
                                           forces.torque[at]), use_muscle_physiology=False)
    # without force-length-velocity the same moments need less activation at the bottom
    assert off.activations[:, vasmed].mean() < result.activations[:, vasmed].mean()


def test_activation_step_caches_resumes_and_merges(tmp_path: Path) -> None:
    from test_dataset import make_session

    from bige.training.activations import build_activations, plan
    from bige.training.dataset import DatasetConfig, build_dataset, load_dataset

    session = make_session(tmp_path / "s", with_dynamics=False)
    (session / "OpenSimData" / "Kinematics" / "walking1.mot").unlink()
    build_dataset([session], tmp_path / "ds", DatasetConfig(n_frames=12, holdout=()))
    generic = data_path("models/LaiUhlrich2022.osim")
    assert len(plan(tmp_path / "ds", generic)) == 5
    seen: list[dict] = []
    summary = build_activations(tmp_path / "ds", generic, jobs=2, progress=seen.append)
    assert len(seen) == 5 and summary["reps"] == 5 and summary["muscle_physiology"] is False
    data = load_dataset(tmp_path / "ds")
    assert data.arrays["has_activations"].all()
    act = data.arrays["activations"]
    assert act.shape == (10, 12, 80) and (act >= 0).all() and (act <= 1).all()
    vasmed_r, vasmed_l = MUSCLES.index("vasmed_r"), MUSCLES.index("vasmed_l")
    np.testing.assert_array_equal(act[1, :, vasmed_l], act[0, :, vasmed_r])   # mirrored copy
    assert act[0, :, vasmed_r].max() > act[0, 0, vasmed_r]     # rises towards the bottom
    again: list[dict] = []
    build_activations(tmp_path / "ds", generic, jobs=1, progress=again.append)
    assert again == [], "finished reps are not recomputed"
    cached = sorted(p.name for p in (tmp_path / "ds" / "activations").glob("*.sto"))
    assert len(cached) == 5 and "/activation" in (tmp_path / "ds" / "activations" / cached[0]).read_text()
