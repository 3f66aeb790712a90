"""Motion: joint kinematics of the Lai-Arnold model over time, in the model's coordinate order."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .coordinates import COORDINATES, INDEX, IS_ROTATION, mirror_coordinates


@dataclass(frozen=True, eq=False)
class Motion:
    """Kinematics of one recording.

    time:   (T,) seconds, strictly increasing (steps may be irregular).
    q:      (T, 33) coordinates in COORDINATES order; rotations in radians, translations in metres.
    extras: other columns of the source file by name, e.g. "vasmed_r/activation" -> (T,), unconverted.
    name:   a label, usually the file's stem.
    """

    time: np.ndarray
    q: np.ndarray
    extras: Mapping[str, np.ndarray] = field(default_factory=dict)
    name: str = ""

    def __post_init__(self) -> None:
        time = np.asarray(self.time, dtype=np.float64)
        q = np.asarray(self.q, dtype=np.float64)
        if time.ndim != 1 or q.shape != (time.shape[0], len(COORDINATES)):
            raise ValueError(f"Motion needs time (T,) and q (T, 33); got {time.shape}, {q.shape}")
        if time.shape[0] > 1 and not np.all(np.diff(time) > 0):
            raise ValueError("Motion time must be strictly increasing")
        extras = {k: np.asarray(v, dtype=np.float64) for k, v in self.extras.items()}
        for key, value in extras.items():
            if value.shape != time.shape:
                raise ValueError(f"extra column {key!r} has shape {value.shape}, expected {time.shape}")
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "extras", extras)

    @property
    def n_frames(self) -> int:
        return int(self.time.shape[0])

    @property
    def duration(self) -> float:
        return float(self.time[-1] - self.time[0])

    @property
    def rate(self) -> float:
        """Frames per second from the median time step (robust to a few irregular steps)."""
        if self.n_frames < 2:
            return float("nan")
        return float(1.0 / np.median(np.diff(self.time)))

    @property
    def is_regular(self) -> bool:
        """True when every time step is within 1 % of the median step."""
        if self.n_frames < 3:
            return True
        dt = np.diff(self.time)
        return bool(np.all(np.abs(dt - np.median(dt)) <= 0.01 * np.median(dt)))

    def coordinate(self, name: str) -> np.ndarray:
        """One coordinate over time (radians or metres)."""
        return self.q[:, INDEX[name]]

    def degrees(self) -> np.ndarray:
        """A copy of q with rotations in degrees (translations stay in metres)."""
        out = self.q.copy()
        out[:, IS_ROTATION] = np.degrees(out[:, IS_ROTATION])
        return out

    def with_(self, **changes: object) -> Motion:
        """A copy with some fields replaced."""
        fields = {"time": self.time, "q": self.q, "extras": self.extras, "name": self.name}
        fields.update(changes)
        return Motion(**fields)  # type: ignore[arg-type]

    def at_times(self, times: np.ndarray) -> Motion:
        """Interpolate at new times inside [time[0], time[-1]]: cubic for coordinates (keeps the
        peaks that linear interpolation cuts), linear for extras (activations must stay in [0, 1])."""
        from scipy.interpolate import CubicSpline

        times = np.asarray(times, dtype=np.float64)
        if times.ndim != 1 or times.size == 0:
            raise ValueError("at_times needs a non-empty 1-D array of times")
        if times[0] < self.time[0] - 1e-9 or times[-1] > self.time[-1] + 1e-9:
            raise ValueError("at_times can only interpolate inside the motion's time span")
        times = np.clip(times, self.time[0], self.time[-1])
        if self.n_frames >= 4:
            q = CubicSpline(self.time, self.q, axis=0)(times)
        else:
            q = np.stack([np.interp(times, self.time, col) for col in self.q.T], axis=1)
        extras = {k: np.interp(times, self.time, v) for k, v in self.extras.items()}
        return Motion(times, q, extras, self.name)

    def resample(self, rate: float) -> Motion:
        """Resample to a regular grid of `rate` frames per second starting at time[0]."""
        if not rate > 0:
            raise ValueError(f"rate must be positive, got {rate}")
        n = int(np.floor(self.duration * rate + 1e-6)) + 1
        return self.at_times(self.time[0] + np.arange(n) / rate)

    def resample_frames(self, n_frames: int) -> Motion:
        """Resample to exactly `n_frames` evenly spaced frames spanning the whole motion."""
        if n_frames < 2:
            raise ValueError(f"n_frames must be at least 2, got {n_frames}")
        return self.at_times(np.linspace(self.time[0], self.time[-1], n_frames))

    def between(self, start: float, end: float) -> Motion:
        """The frames with start <= time <= end (no interpolation)."""
        keep = (self.time >= start - 1e-9) & (self.time <= end + 1e-9)
        if keep.sum() < 2:
            raise ValueError(f"fewer than 2 frames between {start} s and {end} s")
        return Motion(
            self.time[keep], self.q[keep], {k: v[keep] for k, v in self.extras.items()}, self.name
        )

    def mirrored(self) -> Motion:
        """Reflect across the sagittal plane: left and right swap (extras named *_r/*_l too)."""
        extras = {}
        for key, value in self.extras.items():
            extras[_swap_side_in_label(key)] = value
        return Motion(self.time, mirror_coordinates(self.q), extras, self.name)


def _swap_side_in_label(label: str) -> str:
    """vasmed_r/activation -> vasmed_l/activation; path parts without a side stay."""
    parts = []
    for part in label.split("/"):
        if part.endswith("_r"):
            part = part[:-2] + "_l"
        elif part.endswith("_l"):
            part = part[:-2] + "_r"
        parts.append(part)
    return "/".join(parts)
