"""Find the repetitions of a squat (or sit-to-stand) in a trial.

The supplementary's method looks for valleys of the knee angular velocity after Savitzky-Golay
smoothing (window 0.35 s, order 3). Velocity valleys also occur at the bottom of every squat, so
it then needs a search over start/stop pairs. We use the same smoothing but work on knee flexion
itself, which makes the structure explicit: a repetition is one prominent peak of knee flexion
with the athlete standing (knee flexion near its minimum) on both sides.

1. flexion(t) = the larger of left and right knee flexion (so asymmetric squats count), in degrees,
   on a regular time grid, smoothed with Savitzky-Golay (0.35 s, order 3).
2. Peaks: scipy's find_peaks with a prominence of at least `min_depth_deg` and of 40 % of the
   trial's flexion range, at least `min_gap_s` apart.
3. Standing level S: the 5th percentile of flexion. A peak is a full repetition only if the
   flexion falls to within 20 % of (peak - S) of S on both sides before the neighbouring peaks
   (a trial that starts or ends mid-squat drops that partial repetition).
4. Boundaries: between a peak and its neighbour, the rep starts (ends) at the last (first) frame
   whose flexion is within `standing_fraction` of the way from the local minimum up to the peak.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .coordinates import to_origin
from .motion import Motion


@dataclass(frozen=True)
class Rep:
    """One repetition: times in seconds of the source trial; depth in degrees of knee flexion."""

    start: float
    end: float
    peak: float
    depth_deg: float

    @property
    def duration(self) -> float:
        return self.end - self.start


def knee_flexion_deg(motion: Motion) -> np.ndarray:
    """The larger of left and right knee flexion per frame, in degrees."""
    both = np.stack([motion.coordinate("knee_angle_r"), motion.coordinate("knee_angle_l")])
    return np.degrees(both.max(axis=0))


def smooth(signal: np.ndarray, rate: float, window_s: float = 0.35) -> np.ndarray:
    """Savitzky-Golay smoothing with a window of `window_s` seconds (odd, at least 5 frames)."""
    from scipy.signal import savgol_filter

    window = max(5, int(round(window_s * rate)) | 1)
    if signal.size < window:
        return signal.copy()
    return savgol_filter(signal, window, polyorder=3)


def find_reps(
    motion: Motion,
    min_depth_deg: float = 25.0,
    min_gap_s: float = 0.8,
    standing_fraction: float = 0.1,
) -> list[Rep]:
    """The repetitions of a squat or sit-to-stand trial, in time order."""
    from scipy.signal import find_peaks

    if motion.n_frames < 10:
        return []
    rate = motion.rate
    # Smoothing and peak spacing assume a regular grid; irregular files are resampled first.
    grid = motion if motion.is_regular else motion.resample(rate)
    time = grid.time
    flexion = smooth(knee_flexion_deg(grid), rate)

    span = float(np.ptp(flexion))
    prominence = max(min_depth_deg, 0.4 * span)
    peaks, _ = find_peaks(flexion, prominence=prominence, distance=max(1, int(min_gap_s * rate)))
    standing = float(np.percentile(flexion, 5))

    reps = []
    bounds = np.concatenate([[0], peaks, [flexion.size - 1]])
    for k, peak in enumerate(peaks):
        before = flexion[bounds[k] : peak + 1]
        after = flexion[peak : bounds[k + 2] + 1]
        height = flexion[peak] - standing
        if min(before.min(), after.min()) > standing + 0.2 * height:
            continue  # not standing on one side: a partial repetition at the trial's edge
        start_level = before.min() + standing_fraction * (flexion[peak] - before.min())
        end_level = after.min() + standing_fraction * (flexion[peak] - after.min())
        start = bounds[k] + int(np.flatnonzero(before <= start_level)[-1])
        end = peak + int(np.flatnonzero(after <= end_level)[0])
        reps.append(
            Rep(
                start=float(time[start]),
                end=float(time[end]),
                peak=float(time[peak]),
                depth_deg=float(flexion[peak]),
            )
        )
    return reps


def rep_kinematics(motion: Motion, spans: list[tuple[float, float]], frames: int
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Each rep resampled to `frames` with its pelvis (x, z) moved to start at zero: q (reps,
    frames, 33), and the (tx, tz) removed from each rep (reps, 2)."""
    parts = [to_origin(motion.between(s, e).resample_frames(frames).q) for s, e in spans]
    return np.stack([p[0] for p in parts]), np.stack([p[1] for p in parts])
