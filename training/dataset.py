"""Build the training set: squat and sit-to-stand reps resampled to a fixed number of frames.

Each rep keeps its real duration, subject, trial and source file. The split is by subject; the
training subjects' reps get left-right mirrored copies (augmentation; mirroring twice is the
identity). The result is a cache folder with `reps.npz` and a small `manifest.json`; building
twice from the same inputs gives the same arrays (no randomness, inputs taken in sorted order).

Reps are put in a canonical place: pelvis_tx and pelvis_tz start at zero (the lab position
removed, a rigid horizontal translation; `origin` keeps what was removed). Heading is left as
recorded: a global yaw cannot be folded into pelvis_rotation exactly (the pelvis rotates z-x-y),
and the shared subjects all face +x (mean pelvis rotation within 2 degrees).

Frames per rep: 100 by default. The VQ-VAE downsamples twice by 2, so the length must be divisible
by 4 (the paper's 101 is not); 100 frames over a 1.2-2.2 s rep is 45-85 Hz, near the 60 Hz of the
paper's data, and gives 25 tokens per motion.
"""

from __future__ import annotations

import hashlib
import json
import logging
import re
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from bige.runtime.coordinates import COORDINATES, MUSCLES, mirror_coordinates, mirror_muscles, to_origin
from bige.runtime.errors import BigeError
from bige.runtime.motion import Motion
from bige.runtime.motion_io import atomic_write_text, motion_from_table, read_motion, read_table
from bige.runtime.opencap import Session, load_session
from bige.runtime.segment import find_reps

log = logging.getLogger("bige")

FORMAT_VERSION = 1


@dataclass(frozen=True)
class DatasetConfig:
    n_frames: int = 100
    holdout: tuple[str, ...] = ()      # subjects for the test split; default: the last by name
    mirror: bool = True                # mirrored copies of the training subjects' reps
    activities: tuple[str, ...] = ("squat", "sts")

    def __post_init__(self) -> None:
        if self.n_frames < 8 or self.n_frames % 4:
            raise BigeError(f"n_frames must be a multiple of 4 and at least 8, got {self.n_frames}")


@dataclass(frozen=True)
class RepRecord:
    subject: str
    trial: str
    activity: str
    source: str       # the kinematics file the rep was cut from
    rep: int          # 1-based rep number within the trial
    start: float      # seconds in the source trial
    end: float
    mirrored: bool
    split: str        # "train" or "test"


def activity_of(trial: str) -> str | None:
    """'squat' or 'sts' from a trial's name, None for anything else (walking, jumps, ...)."""
    name = trial.lower()
    if "squat" in name:
        return "squat"
    if re.match(r"sts", name) or "sittostand" in name or "sit_to_stand" in name:
        return "sts"
    return None


def _same_recording(a: Motion, b: Motion) -> bool:
    """Two IK solutions of one recording: same time vector, knee flexion nearly identical shape."""
    if a.n_frames != b.n_frames or not np.allclose(a.time, b.time, atol=1e-6):
        return False
    ka, kb = a.coordinate("knee_angle_r"), b.coordinate("knee_angle_r")
    return bool(np.corrcoef(ka, kb)[0, 1] > 0.95)


def _load_trials(session: Session, activities: tuple[str, ...]) -> list[tuple[str, str, Motion, Path]]:
    """(trial, activity, motion, path) for the session's trials of the wanted activities, with
    duplicates (the same recording processed by two IK pipelines) dropped: the one with the
    patella columns (OpenSim's own IK output) is kept, else the first by name."""
    kept: list[tuple[str, str, Motion, Path, int]] = []
    for trial, path in sorted(session.trials.items()):
        activity = activity_of(trial)
        if activity not in activities:
            log.info("%s: skipped (not a squat or sit-to-stand trial)", path)
            continue
        table = read_table(path)
        motion = motion_from_table(table)
        n_columns = len(table.labels)
        duplicate = next((i for i, k in enumerate(kept) if _same_recording(k[2], motion)), None)
        if duplicate is None:
            kept.append((trial, activity, motion, path, n_columns))
        elif n_columns > kept[duplicate][4]:
            log.info("%s: same recording as %s; keeping %s", path, kept[duplicate][3], path.name)
            kept[duplicate] = (trial, activity, motion, path, n_columns)
        else:
            log.info("%s: same recording as %s; skipped", path, kept[duplicate][3])
    return [(t, a, m, p) for t, a, m, p, _ in kept]


def _activations_for(session: Session, trial: str, rep: Motion) -> np.ndarray | None:
    """OpenCap's muscle-driven activations (T, 80) for a rep, from the Dynamics file whose time
    span covers the rep; None when the session has none."""
    for path in session.dynamics.get(trial, []):
        result = read_motion(path)
        if result.time[0] <= rep.time[0] + 0.02 and result.time[-1] >= rep.time[-1] - 0.02:
            labels = [f"{m}/activation" for m in MUSCLES]
            if not all(label in result.extras for label in labels):
                raise BigeError(f"{path}: missing some of the 80 '<muscle>/activation' columns")
            times = np.clip(rep.time, result.time[0], result.time[-1])
            return np.stack([np.interp(times, result.time, result.extras[lab]) for lab in labels], 1)
    return None


def build_dataset(sources: list[Path], out: Path, config: DatasetConfig = DatasetConfig()) -> dict:
    """Cut, resample, split and mirror; write `out/reps.npz` and `out/manifest.json`."""
    sessions = sorted((load_session(s) for s in sources), key=lambda s: s.subject)
    subjects = [s.subject for s in sessions]
    if len(set(subjects)) != len(subjects):
        raise BigeError(f"two sources have the same subject name: {subjects}")
    holdout = config.holdout or ((subjects[-1],) if len(subjects) > 1 else ())
    unknown = set(holdout) - set(subjects)
    if unknown:
        raise BigeError(f"--holdout {', '.join(sorted(unknown))}: no such subject ({', '.join(subjects)})")

    records: list[RepRecord] = []
    q_list, durations, acts, origins = [], [], [], []
    for session in sessions:
        split = "test" if session.subject in holdout else "train"
        for trial, activity, motion, path in _load_trials(session, config.activities):
            reps = find_reps(motion)
            log.info("%s: %d reps", path, len(reps))
            for number, rep in enumerate(reps, start=1):
                cut = motion.between(rep.start, rep.end)
                fixed = cut.resample_frames(config.n_frames)
                q_fixed, offset = to_origin(fixed.q)
                fixed = fixed.with_(q=q_fixed)
                activation = _activations_for(session, trial, fixed)
                variants = [(False, fixed.q, activation)]
                if config.mirror and split == "train":
                    mirrored = None if activation is None else mirror_muscles(activation)
                    variants.append((True, mirror_coordinates(fixed.q), mirrored))
                for is_mirror, q, a in variants:
                    origins.append(offset * np.array([1.0, -1.0 if is_mirror else 1.0]))
                    records.append(RepRecord(session.subject, trial, activity, str(path), number,
                                             rep.start, rep.end, is_mirror, split))
                    q_list.append(q)
                    durations.append(rep.duration)
                    acts.append(a)
    if not records:
        raise BigeError("no squat or sit-to-stand reps found in the sources")

    q_all = np.stack(q_list).astype(np.float32)                       # (N, T, 33)
    has_act = np.array([a is not None for a in acts])
    act_all = np.stack([np.full((config.n_frames, len(MUSCLES)), np.nan) if a is None else a
                        for a in acts]).astype(np.float32)            # (N, T, 80), NaN if absent
    arrays = {
        "q": q_all,
        "duration": np.array(durations, dtype=np.float32),
        "origin": np.array(origins, dtype=np.float32),                # (N, 2) removed tx, tz
        "activations": act_all,
        "has_activations": has_act,
        "mirrored": np.array([r.mirrored for r in records]),
        "split": np.array([r.split for r in records]),
        "subject": np.array([r.subject for r in records]),
        "trial": np.array([r.trial for r in records]),
        "activity": np.array([r.activity for r in records]),
    }
    manifest = {
        "format_version": FORMAT_VERSION,
        "config": asdict(config) | {"holdout": list(holdout)},
        "coordinates": list(COORDINATES),
        "units": "rotations in radians, translations in metres; duration in seconds",
        "n_frames": config.n_frames,
        "n_reps": len(records),
        "counts": _counts(records),
        "subjects": {s.subject: asdict(s.info) | {"source": str(s.root),
                                                  "model": str(s.model) if s.model else None}
                     for s in sessions},
        "activation_source": "opencap muscle-driven" if has_act.any() else None,
        "reps": [asdict(r) for r in records],
    }
    write_dataset(out, arrays, manifest)
    return manifest


def content_hash(arrays: dict[str, np.ndarray]) -> str:
    digest = hashlib.sha256()
    for key in sorted(arrays):
        digest.update(key.encode())
        digest.update(np.ascontiguousarray(arrays[key]).tobytes())
    return digest.hexdigest()


def write_dataset(out: Path, arrays: dict[str, np.ndarray], manifest: dict) -> None:
    """reps.npz and manifest.json (with the arrays' content hash), each written then renamed."""
    manifest["content_sha256"] = content_hash(arrays)
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / ".reps.npz.tmp"
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
    tmp.replace(out / "reps.npz")
    atomic_write_text(out / "manifest.json", json.dumps(manifest, indent=1) + "\n")


def _counts(records: list[RepRecord]) -> dict[str, dict[str, int]]:
    counts: dict[str, dict[str, int]] = {}
    for r in records:
        key = f"{r.split}/{r.activity}" + ("/mirrored" if r.mirrored else "")
        per = counts.setdefault(r.subject, {})
        per[key] = per.get(key, 0) + 1
    return counts


@dataclass(frozen=True)
class Dataset:
    """A built dataset, loaded back: arrays by name plus the manifest."""

    arrays: dict[str, np.ndarray]
    manifest: dict

    def select(self, split: str, mirrored: bool | None = None) -> np.ndarray:
        """Indices of the reps of one split (optionally only originals or only mirrors)."""
        keep = self.arrays["split"] == split
        if mirrored is not None:
            keep &= self.arrays["mirrored"] == mirrored
        return np.flatnonzero(keep)


def load_dataset(folder: Path) -> Dataset:
    folder = Path(folder)
    try:
        manifest = json.loads((folder / "manifest.json").read_text())
        with np.load(folder / "reps.npz") as data:
            arrays = {k: data[k] for k in data.files}
    except FileNotFoundError as err:
        raise BigeError(f"{folder}: not a bige dataset ({Path(err.filename).name} missing)") from None
    if manifest.get("format_version") != FORMAT_VERSION:
        raise BigeError(f"{folder}: dataset format {manifest.get('format_version')}, "
                        f"this bige reads {FORMAT_VERSION}; rebuild it")
    return Dataset(arrays, manifest)
