"""The activation dataset step: 80 muscle activations per frame for every rep of a dataset.

For each original rep (mirrored copies take their original's activations, sides swapped):
- reps whose session already has OpenCap's muscle-driven results keep those (dataset builder);
- otherwise OpenSim static optimisation on the rep's frames, with the subject's scaled model
  (or the generic one), and ground reaction forces measured by force plates where the trial has
  them (`<subject>/ID/<trial>_grf.mot`), estimated from the whole-body dynamics elsewhere.

Each rep is cached as `<dataset>/activations/<subject>__<trial>__rep<k>.sto` (OpenSim's
`<muscle>/activation` columns) with a `.json` beside it (residuals, reserves, GRF source, wall
time), so an interrupted run resumes where it stopped. When all reps are done, the dataset's
`reps.npz` gets the activations and its manifest says which settings produced them.
"""

from __future__ import annotations

import json
import logging
import re
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bige.runtime.coordinates import mirror_muscles
from bige.runtime.errors import BigeError
from bige.runtime.motion import Motion
from bige.runtime.motion_io import (
    atomic_write_text,
    read_activations,
    read_motion,
    read_table,
    write_activations,
)
from bige.runtime.skeleton import read_skeleton
from bige.training.dataset import load_dataset, write_dataset
from bige.training.grf import GroundForces, estimate_grf, measured_grf
from bige.training.static_optimization import StaticOptimizationResult

log = logging.getLogger("bige")

# Thresholds for flagging a rep (after Hicks et al. 2015, "Is my model good enough?"): peak pelvis
# residual force over 5 % of body weight, residual moment over 1 % of body weight x 1 m, or a
# reserve moment over 25 N m (a reserve that large carries a real share of a joint moment;
# REFERENCE §4 saw the hip-rotation reserve reach 42 N m with a foot-centre COP).
RESIDUAL_FORCE_FRACTION = 0.05
RESIDUAL_MOMENT_FRACTION = 0.01
RESERVE_LIMIT_NM = 25.0


@dataclass(frozen=True)
class RepJob:
    key: str                # file stem of the cache
    source: str             # the trial file
    start: float
    end: float
    q: np.ndarray           # (T, 33) the dataset's frames
    model: str              # .osim used
    grf_file: str | None    # measured force plates, when the trial has them
    physiology: bool


def measured_grf_file(source: Path) -> Path | None:
    """nimble layout: <subject>/IK/<trial>[_manual_scaling]_ik.mot -> <subject>/ID/<trial>_grf.mot"""
    if source.parent.name != "IK":
        return None
    trial = re.sub(r"(_manual_scaling)?_ik$", "", source.stem)
    candidate = source.parent.parent / "ID" / f"{trial}_grf.mot"
    return candidate if candidate.is_file() else None


def lowpass_motion(motion: Motion, cutoff_hz: float = 6.0) -> Motion:
    """The motion on a regular grid with its coordinates low-pass filtered (4th-order
    Butterworth, forward and backward), as is usual before inverse dynamics."""
    from scipy.signal import butter, filtfilt

    if not motion.is_regular:
        motion = motion.resample(motion.rate)
    b, a = butter(4, cutoff_hz / (motion.rate / 2.0))
    return motion.with_(q=filtfilt(b, a, motion.q, axis=0, padlen=min(15, motion.n_frames - 1)))


def _forces_for(job: RepJob, trial: Motion, motion: Motion) -> tuple[GroundForces, str]:
    """Ground reaction forces at the frames of `motion`, from the whole filtered `trial`."""
    skeleton = read_skeleton(job.model)
    if job.grf_file is not None:
        measured = measured_grf(read_table(job.grf_file))
        source = "measured"
    else:
        measured = estimate_grf(trial, skeleton)
        source = "estimated"
    # interpolate the trial's forces at the rep's frames
    def at(a: np.ndarray) -> np.ndarray:
        flat = a.reshape(a.shape[0], -1)
        out = np.column_stack([np.interp(motion.time, measured.time, col) for col in flat.T])
        return out.reshape((motion.n_frames,) + a.shape[1:])

    return GroundForces(motion.time, at(measured.force), at(measured.point), at(measured.torque)), source


# Seconds of the trial added on both sides of a rep for static optimisation, so the edge effects
# of OpenSim's coordinate filter fall outside the rep (without it the first frames carried
# pelvis residuals of several hundred newtons).
PAD_S = 0.3


def run_job(job: RepJob, folder: Path) -> dict:
    """Static optimisation of one rep; writes the .sto and .json cache files."""
    import opensim

    from bige.training.static_optimization import static_optimization

    opensim.Logger.setLevelString("error")
    time = np.linspace(job.start, job.end, job.q.shape[0])
    step = time[1] - time[0]
    # One filtered trial drives both the GRF estimate and static optimisation, so the pelvis
    # residuals measure the dynamics, not two filters' disagreement. OpenSim's own 6 Hz filter
    # stays on (it barely changes a signal already filtered at 6 Hz): without it AnalyzeTool
    # fits GCV splines whose accelerations oscillated (pelvis residuals of +-120 N).
    trial = lowpass_motion(read_motion(job.source))
    before = int(min(PAD_S, job.start - trial.time[0]) / step)
    after = int(min(PAD_S, trial.time[-1] - job.end) / step)
    window = np.concatenate([time[0] - step * np.arange(before, 0, -1), time,
                             time[-1] + step * np.arange(1, after + 1)])
    motion = trial.at_times(window).with_(name=job.key, extras={})
    forces, grf_source = _forces_for(job, trial, motion)
    result = static_optimization(motion, Path(job.model), forces, use_muscle_physiology=job.physiology)
    activations = np.column_stack([np.interp(time, result.time, a) for a in result.activations.T])
    write_activations(folder / f"{job.key}.sto", time, activations)
    inside = (result.time >= time[0] - 1e-9) & (result.time <= time[-1] + 1e-9)
    result = StaticOptimizationResult(
        result.time[inside], result.activations[inside],
        {k: v[inside] for k, v in result.residuals.items()},
        {k: v[inside] for k, v in result.reserves.items()}, result.seconds)
    mass = read_skeleton(job.model).total_mass
    weight = mass * 9.80665
    info = {
        "key": job.key, "source": job.source, "model": job.model, "grf": grf_source,
        "muscle_physiology": job.physiology, "seconds": round(result.seconds, 2),
        "frames": int(time.size),
        "peak_residual_force_n": round(result.peak_residual_force, 3),
        "peak_residual_moment_nm": round(result.peak_residual_moment, 3),
        "peak_reserve_nm": round(result.peak_reserve, 3),
        "peak_reserve_by_coordinate": {c: round(float(np.abs(v).max()), 3)
                                       for c, v in result.reserves.items()},
        "flagged": bool(result.peak_residual_force > RESIDUAL_FORCE_FRACTION * weight
                        or result.peak_residual_moment > RESIDUAL_MOMENT_FRACTION * weight
                        or result.peak_reserve > RESERVE_LIMIT_NM),
    }
    atomic_write_text(folder / f"{job.key}.json", json.dumps(info, indent=1) + "\n")
    return info


def plan(dataset_dir: Path, generic_model: Path, physiology: bool = False,
         only: Callable[[dict], bool] | None = None, include_done: bool = False,
         measured_grf: bool = True) -> list[RepJob]:
    """The jobs for every original rep that has no activations yet (every original rep with
    `include_done`); `measured_grf=False` leaves out the force plates (estimated GRFs only)."""
    data = load_dataset(dataset_dir)
    subjects = data.manifest["subjects"]
    jobs = []
    for i, rep in enumerate(data.manifest["reps"]):
        done = data.arrays["has_activations"][i] and not include_done
        if rep["mirrored"] or done or (only and not only(rep)):
            continue
        model = subjects[rep["subject"]].get("model") or str(generic_model)
        grf = measured_grf_file(Path(rep["source"])) if measured_grf else None
        jobs.append(RepJob(
            key=rep_key(rep), source=rep["source"], start=rep["start"], end=rep["end"],
            q=data.arrays["q"][i], model=model, grf_file=None if grf is None else str(grf),
            physiology=physiology))
    return jobs


def rep_key(rep: dict) -> str:
    return f"{rep['subject']}__{rep['trial']}__rep{rep['rep']}"


def build_activations(
    dataset_dir: Path,
    generic_model: Path,
    physiology: bool = False,
    jobs: int = 2,
    progress: Callable[[dict], None] | None = None,
) -> dict:
    """Run (or resume) static optimisation for every rep, then store the activations in the
    dataset. Returns a summary."""
    if not Path(generic_model).is_file():
        raise BigeError(f"{generic_model}: no such model (the generic LaiUhlrich2022.osim)")
    folder = Path(dataset_dir) / "activations"
    folder.mkdir(exist_ok=True)
    todo = [j for j in plan(dataset_dir, generic_model, physiology)
            if not (folder / f"{j.key}.json").exists()]
    log.info("%d reps to optimise (%d workers)", len(todo), jobs)
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        for info in pool.map(run_job, todo, [folder] * len(todo)):
            if progress is not None:
                progress(info)
    return merge_activations(dataset_dir, physiology)


def merge_activations(dataset_dir: Path, physiology: bool) -> dict:
    """Put the cached activations into reps.npz (mirrors get their original's, sides swapped)."""
    dataset_dir = Path(dataset_dir)
    data = load_dataset(dataset_dir)
    folder = dataset_dir / "activations"
    arrays = dict(data.arrays)
    act, has = arrays["activations"].copy(), arrays["has_activations"].copy()
    infos = []
    for i, rep in enumerate(data.manifest["reps"]):
        if has[i] and not rep["mirrored"]:
            continue                                    # OpenCap's own activations
        original = dict(rep, mirrored=False)
        cache = folder / f"{rep_key(original)}.sto"
        if not cache.exists():
            raise BigeError(f"{cache}: missing; run the activations step again to finish it")
        values = read_activations(cache)
        act[i] = mirror_muscles(values) if rep["mirrored"] else values
        has[i] = True
        if not rep["mirrored"]:
            infos.append(json.loads(cache.with_suffix(".json").read_text()))
    if any(i["muscle_physiology"] != physiology for i in infos):
        raise BigeError(f"{folder}: cached reps were made with another muscle-physiology setting")
    arrays["activations"], arrays["has_activations"] = act.astype(np.float32), has
    manifest = dict(data.manifest)
    manifest["activation_source"] = {
        "method": "OpenSim static optimisation",
        "muscle_physiology": physiology,
        "grf": sorted({i["grf"] for i in infos}),
        "reps": len(infos),
        "flagged": [i["key"] for i in infos if i["flagged"]],
        "seconds_total": round(sum(i["seconds"] for i in infos), 1),
    }
    write_dataset(dataset_dir, arrays, manifest)
    return manifest["activation_source"]
