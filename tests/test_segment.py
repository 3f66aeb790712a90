"""Squat repetitions: exactly 5 in every shared squat trial, each standing-to-standing."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SQUAT_TRIALS, data_path
from scipy.signal import find_peaks

from bige.runtime import Motion, read_motion
from bige.runtime.coordinates import INDEX
from bige.runtime.segment import find_reps, knee_flexion_deg, smooth


@pytest.mark.parametrize("relative", SQUAT_TRIALS)
def test_five_reps_each_standing_to_standing(relative: str) -> None:
    motion = read_motion(data_path(relative))
    reps = find_reps(motion)
    assert len(reps) == 5
    flexion = smooth(knee_flexion_deg(motion), motion.rate)
    standing, deepest = np.percentile(flexion, 2), flexion.max()
    for rep, following in zip(reps, reps[1:] + [None], strict=True):
        inside = (motion.time >= rep.start) & (motion.time <= rep.end)
        curve = flexion[inside]
        depth = curve.max() - standing
        # starts and ends standing: knee flexion near its minimum
        assert curve[0] - standing < 0.2 * depth and curve[-1] - standing < 0.2 * depth
        assert depth > 0.5 * (deepest - standing)
        peaks, _ = find_peaks(curve, prominence=0.3 * depth)
        assert len(peaks) == 1, "one knee-flexion peak per rep"
        assert 0.8 < rep.duration < 4.0
        if following is not None:
            assert rep.end <= following.start


def test_synthetic_squats_with_irregular_time_steps() -> None:
    rng = np.random.default_rng(3)
    time = np.cumsum(rng.uniform(0.018, 0.022, 600))  # ~50 Hz, irregular
    time -= time[0]
    phase = np.clip((time - 1.0) / 2.0, 0, None)
    knee = np.where((phase > 0) & (phase < 4), np.sin(np.pi * phase) ** 2, 0.0) * 1.6
    q = np.zeros((time.size, 33))
    q[:, INDEX["knee_angle_r"]] = knee
    q[:, INDEX["knee_angle_l"]] = knee * 0.9
    reps = find_reps(Motion(time, q))
    assert len(reps) == 4
    for k, rep in enumerate(reps):
        assert rep.peak == pytest.approx(1.0 + 2 * k + 1.0, abs=0.05)
        assert rep.depth_deg == pytest.approx(np.degrees(1.6), abs=2)


def test_no_reps_in_a_still_motion() -> None:
    time = np.arange(300) / 100
    assert find_reps(Motion(time, np.zeros((300, 33)))) == []
