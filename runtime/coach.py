"""Personal coaching: the smallest change to an athlete's own squat that meets the constraints.

1. Segment the athlete's reps and encode each with the bundle's encoder: the athlete's latents.
2. Guided search (search.py) started from the codes of the athlete's own reps and of the training
   reps that look most like them, with the proximity term pulling toward the athlete's latents
   instead of the training data's, and a likeness term (terms.likeness: coordinate differences to
   the nearest athlete rep, scaled to metres) so the search prefers small changes
   (`CoachConfig.likeness`). Latent proximity alone is not enough: for an athlete the VQ-VAE
   reconstructs poorly, nearby latents can decode to squats far from theirs. If no candidate meets
   every constraint, the pull is relaxed (divided by 4) and the search runs again, at most
   `relaxations` times.
3. Of the candidates that meet every constraint, the corrected squat is the one closest to one of
   the athlete's reps by forward-kinematics joint-position distance (mean over frames and joint
   centres, both pelvis-aligned); that rep is its "before".
4. Before and after are scored alike (scoring.score_reps) and the differences said in plain words.

With a subject's scaled model (`skeleton`), FK uses it everywhere: in the search's foot points,
in the distances, in the video.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .bundle import Bundle, BundleError
from .constraints import Constraints
from .coordinates import INDEX
from .errors import BigeError
from .fk_params import pack
from .kinematics import forward_kinematics
from .motion import Motion
from .objective import Objective
from .scoring import score_reps
from .search import Sample, SearchConfig, search
from .segment import find_reps, rep_kinematics
from .skeleton import Skeleton


@dataclass(frozen=True)
class CoachConfig:
    per_rep: int = 3                    # candidates started from each of the athlete's reps
    lookalikes: int = 5                 # candidates started from the training reps most like them
    proximity: float = 0.01             # weight of the pull toward the athlete's latents
    likeness: float = 1500.0            # weight of terms.likeness (per m^2)
    relaxations: int = 2                # how often the pull may be divided by 4 when nothing meets
    search: SearchConfig = field(default_factory=lambda: SearchConfig(generations=30))


@dataclass
class Coaching:
    spans: list[tuple[float, float]]    # the athlete's reps (s)
    athlete_q: np.ndarray               # (R, F, 33) pelvis-aligned reps
    offsets: np.ndarray                 # (R, 2) pelvis (tx, tz) removed from each rep
    rep: int                            # index of the rep the correction is closest to
    corrected: Sample
    distance_m: float                   # FK joint-position distance corrected <-> that rep
    before: dict
    after: dict
    likeness_weight: float
    candidates: int
    candidates_met: int
    timing: dict


def joint_distance(a: np.ndarray, b: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """Mean distance (m) between joint centres of motions a (A, F, 33) and b (B, F, 33): (A, B)."""
    ja = forward_kinematics(skeleton, a).joint_centers            # (A, F, J, 3)
    jb = forward_kinematics(skeleton, b).joint_centers
    return np.linalg.norm(ja[:, None] - jb[None], axis=-1).mean(axis=(2, 3))


def _lookalike_codes(bundle: Bundle, athlete_q: np.ndarray, skeleton: Skeleton, k: int) -> np.ndarray:
    """(k, L) codes of the training reps whose decoded squats are nearest the athlete's (FK)."""
    if k == 0:
        return np.zeros((0, bundle.tokens), dtype=np.int64)
    codes = np.unique(bundle.bank_codes, axis=0)
    decoded = bundle.decode_codes(codes).astype(np.float64)
    nearest = joint_distance(decoded, athlete_q, skeleton).min(axis=1)
    return codes[np.argsort(nearest)[:k]]


def personal_fk_params(bundle: Bundle, skeleton: Skeleton | None) -> np.ndarray | None:
    """The search graph's foot-chain numbers for a subject's scaled model (None: the bundle's)."""
    if skeleton is None:
        return None
    layout, params = pack(skeleton.foot_chain())
    expected = bundle.manifest["fk"].get("pipeline_signature")
    if expected and layout.signature() != expected:
        raise BundleError(f"{bundle.path}: the subject's model is not of the bundle's model family "
                          "(its joints or functions differ), so its FK cannot run in the bundle's graph")
    return params


def coach(motion: Motion, constraints: Constraints, bundle: Bundle, skeleton: Skeleton | None = None,
          config: CoachConfig = CoachConfig()) -> Coaching:
    reps = find_reps(motion)
    if not reps:
        raise BigeError(f"{motion.name or 'the motion'}: no squat repetition found to coach")
    spans = [(r.start, r.end) for r in reps]
    frames = bundle.frames
    athlete_q, offsets = rep_kinematics(motion, spans, frames)
    latents = bundle.encode(athlete_q)
    fk_params = personal_fk_params(bundle, skeleton)
    body = skeleton or bundle.skeleton
    starts = np.concatenate([np.repeat(bundle.nearest_codes(latents), config.per_rep, axis=0),
                             _lookalike_codes(bundle, athlete_q, body, config.lookalikes)])

    weight = config.likeness
    for attempt in range(config.relaxations + 1):
        objective = Objective(constraints.with_weights(proximity=config.proximity), bank=latents,
                              target=athlete_q, likeness_weight=weight)
        samples, timing = search(bundle, objective, len(starts), config.search, fk_params=fk_params,
                                 starts=starts)
        met = [i for i, s in enumerate(samples) if all(s.met.values())]
        if met or attempt == config.relaxations:
            break
        weight /= 4
    q = np.stack([s.q for s in samples]).astype(np.float64)
    distances = joint_distance(q, athlete_q, body)                   # (candidates, reps)
    pool = met or list(range(len(samples)))
    best = min(pool, key=lambda i: (distances[i].min(), samples[i].objective))
    rep = int(distances[best].argmin())
    duration = spans[rep][1] - spans[rep][0]
    before, after = score_reps(bundle, np.stack([athlete_q[rep], q[best]]), [duration, duration],
                               constraints, body)
    return Coaching(spans, athlete_q, offsets, rep, samples[best], float(distances[best, rep]),
                    before, after, weight, len(samples), len(met), timing)


def _change(name: str, before: float, after: float, unit: str, digits: int = 0) -> str:
    delta = after - before
    return (f"{name} {before:.{digits}f}{unit} -> {after:.{digits}f}{unit} "
            f"({'+' if delta >= 0 else ''}{delta:.{digits}f}{unit})")


def summary(c: Coaching, constraints: Constraints) -> dict:
    """What changes, in numbers and in plain words, with every constraint before and after."""
    b, a = c.before, c.after
    muscle = constraints.muscle
    lines = [
        _change("knee flexion at the bottom", b["knee_depth_deg"], a["knee_depth_deg"], " deg"),
        _change("hip flexion at the bottom", b["hip_depth_deg"], a["hip_depth_deg"], " deg"),
        _change("left-right asymmetry", b["table3"]["asymmetry_deg"], a["table3"]["asymmetry_deg"],
                " deg", 1),
        _change("pelvis tilt at peak activation", b["tilt_at_peak_deg"], a["tilt_at_peak_deg"], " deg"),
        f"{muscle} peak (R/L) {b['peak_activation'][0]:.2f}/{b['peak_activation'][1]:.2f} -> "
        f"{a['peak_activation'][0]:.2f}/{a['peak_activation'][1]:.2f} "
        f"(band {constraints.activation_band[0]:g}-{constraints.activation_band[1]:g})",
    ]
    for name in a["met"]:
        lines.append(f"constraint {name}: {'met' if b['met'][name] else 'not met'} -> "
                     f"{'met' if a['met'][name] else 'NOT met'}")
    headline = ("The corrected squat meets every constraint." if all(a["met"].values())
                else "No candidate met every constraint; this is the best found.")
    if all(b["met"].values()):
        headline += " (The athlete's rep already met them.)"
    start, end = c.spans[c.rep]
    return {
        "headline": headline,
        "rep": c.rep + 1, "rep_start_s": round(start, 3), "rep_end_s": round(end, 3),
        "reps": len(c.spans),
        "joint_distance_mm": round(1000 * c.distance_m, 1),
        "likeness_weight": c.likeness_weight,
        "candidates": c.candidates, "candidates_meeting_constraints": c.candidates_met,
        "changes": lines, "before": b, "after": a,
        "search_seconds": round(c.timing["wall_s"], 2),
    }


def summary_text(s: dict, source: str) -> str:
    out = [f"Coaching for {source}: rep {s['rep']} of {s['reps']} "
           f"({s['rep_start_s']:.2f}-{s['rep_end_s']:.2f} s) is the closest to a squat that meets the "
           f"constraints; the change moves the joints by {s['joint_distance_mm']:.0f} mm on average.",
           s["headline"], ""]
    out += [f"- {line}" for line in s["changes"]]
    return "\n".join(out) + "\n"


def corrected_motion(c: Coaching) -> Motion:
    """The corrected squat on the athlete's rep's time axis and at its place in the lab."""
    q = c.corrected.q.astype(np.float64).copy()
    q[:, [INDEX["pelvis_tx"], INDEX["pelvis_tz"]]] += c.offsets[c.rep]
    start, end = c.spans[c.rep]
    return Motion(np.linspace(start, end, len(q)), q, name="corrected")
