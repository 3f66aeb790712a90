"""Evaluate folders of motions (Tables 2 and 3): load, bring to the bundle's frames, fill in what
the files lack (activations from the bundle's surrogate, foot points from FK)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .bundle import Bundle
from .coordinates import to_origin
from .errors import BigeError
from .metrics import MotionSet
from .motion_io import read_activations, read_motion


def load_motion_set(folder: Path, bundle: Bundle) -> tuple[MotionSet, list[str]]:
    """Every .mot in a folder as one MotionSet at the bundle's frame count. Activations come
    from a `<stem>_activations.sto` beside the file when there is one, else from the surrogate.
    Each motion is moved to start at pelvis_tx = pelvis_tz = 0, as the training reps were."""
    files = sorted(p for p in Path(folder).glob("*.mot"))
    if not files:
        raise BigeError(f"{folder}: no .mot files to evaluate")
    qs, durations, acts = [], [], []
    for path in files:
        motion = read_motion(path)
        if motion.n_frames != bundle.frames or not motion.is_regular:
            motion = motion.resample_frames(bundle.frames)
        q = to_origin(motion.q)[0]
        side = path.with_name(f"{path.stem}_activations.sto")
        activations = None
        if side.is_file():
            values = read_activations(side)
            if len(values) == bundle.frames:
                activations = values
        if activations is None:
            activations = bundle.activations(bundle.normalise(q[None]))[0]
        qs.append(q)
        durations.append(motion.duration)
        acts.append(activations)
    return (MotionSet.from_kinematics(np.stack(qs), np.array(durations), np.stack(acts),
                                      bundle.skeleton), [p.name for p in files])
