"""OpenCap session folders as downloaded, and plain folders of trial files.

An OpenCap session looks like:

    <session>/sessionMetadata.yaml            (older: metadata.yaml) height_m, mass_kg, sex
    <session>/OpenSimData/Kinematics/*.mot    (older sessions: OpenSimData/IK/)
    <session>/OpenSimData/Model/*.osim        the subject-scaled model
    <session>/OpenSimData/Dynamics/<trial>_<rep>/kinematics_activations*.mot
                                              muscle-driven results (optional)

A plain folder of trials (a subject's IK files, as in ../shared/data/trials) is accepted too: its
`IK/` or `Kinematics/` subfolder is used when there is one, else the folder itself.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from .errors import BigeError


@dataclass(frozen=True)
class SubjectInfo:
    """What the session's metadata says about the subject (None where it says nothing)."""

    height_m: float | None = None
    mass_kg: float | None = None
    sex: str | None = None


@dataclass(frozen=True)
class Session:
    """One subject's recordings: trial name -> kinematics file, plus model, metadata, dynamics."""

    root: Path
    subject: str
    trials: dict[str, Path]
    model: Path | None = None
    info: SubjectInfo = field(default_factory=SubjectInfo)
    # trial name -> the muscle-driven results of its reps, in rep order
    dynamics: dict[str, list[Path]] = field(default_factory=dict)


def load_session(root: str | Path) -> Session:
    """Load an OpenCap session folder or a plain folder of trial .mot files."""
    root = Path(root)
    if not root.is_dir():
        raise BigeError(f"{root}: not a folder (expected an OpenCap session or a folder of trials)")
    opensim = root / "OpenSimData"
    base = opensim if opensim.is_dir() else root
    kinematics = next(
        (base / sub for sub in ("Kinematics", "IK") if (base / sub).is_dir()), base
    )
    trials = {p.stem: p for p in sorted(kinematics.glob("*.mot"))}
    if not trials:
        raise BigeError(f"{root}: no .mot trials found in {kinematics}")

    model_dir = opensim / "Model" if opensim.is_dir() else root
    models = sorted(model_dir.glob("*.osim"))
    info, subject = _read_metadata(root)
    return Session(
        root=root,
        subject=subject or root.name,
        trials=trials,
        model=models[0] if models else None,
        info=info,
        dynamics=_find_dynamics(opensim / "Dynamics", trials),
    )


def _read_metadata(root: Path) -> tuple[SubjectInfo, str | None]:
    for name in ("sessionMetadata.yaml", "metadata.yaml"):
        path = root / name
        if path.is_file():
            break
    else:
        return SubjectInfo(), None
    import yaml

    try:
        meta = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        raise BigeError(f"{path}: not valid YAML ({str(err).splitlines()[0]})") from None
    if not isinstance(meta, dict):
        raise BigeError(f"{path}: expected a mapping of keys to values")

    def number(key: str) -> float | None:
        value = meta.get(key)
        if value is None:
            return None
        try:
            return float(value)
        except (TypeError, ValueError):
            raise BigeError(f"{path}: {key} is not a number: {value!r}") from None

    sex = meta.get("sex", meta.get("gender_mf"))
    subject = meta.get("subjectID")
    return (
        SubjectInfo(number("height_m"), number("mass_kg"), None if sex is None else str(sex)),
        None if subject is None else str(subject),
    )


def _find_dynamics(folder: Path, trials: dict[str, Path]) -> dict[str, list[Path]]:
    """Dynamics/<trial>_<rep>/kinematics_activations*.mot, grouped by trial, in rep order."""
    if not folder.is_dir():
        return {}
    found: dict[str, list[tuple[int, Path]]] = {}
    for sub in sorted(folder.iterdir()):
        match = re.fullmatch(r"(.+)_(?:rep)?(\d+)", sub.name)
        files = sorted(sub.glob("kinematics_activations*.mot")) if sub.is_dir() else []
        if match and files and match.group(1) in trials:
            found.setdefault(match.group(1), []).append((int(match.group(2)), files[0]))
    return {trial: [p for _, p in sorted(reps)] for trial, reps in found.items()}
