"""The Motion type: resampling, slicing, mirroring."""

from __future__ import annotations

import numpy as np
import pytest

from bige.runtime import Motion, read_motion
from bige.runtime.coordinates import COORDINATES, INDEX, mirror_coordinates


def synthetic(n: int = 201, rate: float = 100.0) -> Motion:
    time = np.arange(n) / rate
    q = np.zeros((n, 33))
    q[:, INDEX["knee_angle_r"]] = 1.5 * np.sin(np.pi * time / time[-1]) ** 2
    q[:, INDEX["knee_angle_l"]] = 1.4 * np.sin(np.pi * time / time[-1]) ** 2
    q[:, INDEX["pelvis_list"]] = 0.05 * time
    q[:, INDEX["pelvis_ty"]] = 0.93
    return Motion(time, q, {"vasmed_r/activation": np.linspace(0, 1, n)}, "synthetic")


def test_resample_to_rate_keeps_span_and_shape() -> None:
    motion = synthetic()
    for rate in (50.0, 60.0, 120.0):
        out = motion.resample(rate)
        assert out.rate == pytest.approx(rate)
        assert out.time[0] == motion.time[0] and out.time[-1] == pytest.approx(motion.time[-1], abs=1 / rate)
        np.testing.assert_allclose(out.coordinate("knee_angle_r").max(), 1.5, atol=2e-3)


def test_resample_to_frames_is_exact_at_the_ends() -> None:
    motion = synthetic()
    out = motion.resample_frames(100)
    assert out.n_frames == 100
    assert out.time[0] == motion.time[0] and out.time[-1] == motion.time[-1]
    np.testing.assert_allclose(out.q[0], motion.q[0], atol=1e-12)
    np.testing.assert_allclose(out.q[-1], motion.q[-1], atol=1e-12)
    assert out.extras["vasmed_r/activation"].max() <= 1.0


def test_resampling_a_real_trial_round_trips(squat_file) -> None:
    motion = read_motion(squat_file)
    at_60 = motion.resample(60.0)
    back = at_60.at_times(motion.time[motion.time <= at_60.time[-1]])
    error = np.degrees(back.q - motion.q[: back.n_frames])
    # 100 Hz -> 60 Hz -> 100 Hz: the unfiltered IK has content above 30 Hz (noise), so compare
    # the RMS, in degrees, of the sagittal leg angles a squat is about
    legs = [INDEX[f"{c}_{s}"] for c in ("hip_flexion", "knee_angle", "ankle_angle") for s in "rl"]
    assert np.sqrt(np.mean(error[:, legs] ** 2)) < 0.1


def test_between_and_with() -> None:
    motion = synthetic()
    part = motion.between(0.5, 1.0)
    assert part.time[0] == pytest.approx(0.5) and part.time[-1] == pytest.approx(1.0)
    assert part.extras["vasmed_r/activation"].shape == part.time.shape
    assert motion.with_(name="x").name == "x"
    with pytest.raises(ValueError):
        motion.between(5.0, 6.0)


def test_mirror_twice_is_identity_and_swaps_sides() -> None:
    motion = synthetic()
    mirrored = motion.mirrored()
    np.testing.assert_array_equal(mirrored.coordinate("knee_angle_l"), motion.coordinate("knee_angle_r"))
    np.testing.assert_array_equal(mirrored.coordinate("pelvis_list"), -motion.coordinate("pelvis_list"))
    assert "vasmed_l/activation" in mirrored.extras
    twice = mirrored.mirrored()
    np.testing.assert_array_equal(twice.q, motion.q)
    assert list(twice.extras) == list(motion.extras)
    q = np.random.default_rng(1).normal(size=(4, 7, len(COORDINATES)))
    np.testing.assert_array_equal(mirror_coordinates(mirror_coordinates(q)), q)


def test_motion_validates_shapes() -> None:
    with pytest.raises(ValueError):
        Motion(np.arange(3.0), np.zeros((3, 30)))
    with pytest.raises(ValueError):
        Motion(np.array([0.0, 0.2, 0.1]), np.zeros((3, 33)))
