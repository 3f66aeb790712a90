"""Ground reaction forces estimated from the whole-body dynamics, against a worked example and
against measured force plates."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import data_path

from bige.runtime import read_motion, read_table
from bige.runtime.kinematics import forward_kinematics
from bige.runtime.skeleton import default_skeleton, read_skeleton
from bige.training.grf import estimate_grf, measured_grf

EXAMPLE = "reference/static_optimization_synthetic_squat"


def test_estimate_reproduces_the_worked_example() -> None:
    motion = read_motion(data_path(f"{EXAMPLE}/squat_synthetic.mot"))
    ours = estimate_grf(motion, default_skeleton())
    theirs = read_table(data_path(f"{EXAMPLE}/grf_synthetic.mot"))
    inner = slice(10, -10)   # the example's ends differ by filter edge effects
    for foot, side in enumerate("rl"):
        vertical = theirs.column(f"{side}_ground_force_vy")
        assert np.abs(ours.force[inner, foot, 1] - vertical[inner]).max() < 3.0   # N, of ~370
        # the example shifted the centre of pressure until the pelvis-tilt residual was zero;
        # the moment balance about the COM lands within 1 cm of it
        px = theirs.column(f"{side}_ground_force_px")
        assert np.abs(ours.point[inner, foot, 0] - px[inner]).max() < 0.01


@pytest.mark.parametrize("trial", ["squats1", "squatsAsym1"])
def test_estimate_against_measured_force_plates(trial: str) -> None:
    skeleton = read_skeleton(data_path("trials/nimble_subject4/manually_scaled.osim"))
    motion = read_motion(data_path(f"trials/nimble_subject4/IK/{trial}_manual_scaling_ik.mot"))
    measured = measured_grf(read_table(data_path(f"trials/nimble_subject4/ID/{trial}_grf.mot")))
    estimated = estimate_grf(motion, skeleton)
    np.testing.assert_allclose(estimated.time, measured.time)
    weight = measured.vertical.sum(axis=1).mean()
    for foot in range(2):
        r = np.corrcoef(estimated.vertical[:, foot], measured.vertical[:, foot])[0, 1]
        rmse = np.sqrt(np.mean((estimated.vertical[:, foot] - measured.vertical[:, foot]) ** 2))
        # measured: r 0.95-0.97 and 2-4 % of body weight (squats), r 0.87-0.93 and 4-6 % (asym.)
        assert r > 0.85 and rmse < 0.07 * weight, (foot, r, rmse / weight)
    # the plates were assigned to the right feet: each centre of pressure lies under its calcaneus
    pose = forward_kinematics(skeleton, motion.q)
    for foot, side in enumerate("rl"):
        calcn = pose.body_positions[:, skeleton.body_names.index(f"calcn_{side}")]
        lateral = np.median(np.abs(measured.point[:, foot, 2] - calcn[:, 2]))
        assert lateral < 0.06
