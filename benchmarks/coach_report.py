"""`bige coach` on every shared squat trial, against `bige generate`, and the render speed.

For each squat trial: coach it (the preset's constraints, default settings), then compare the
corrected squat's FK joint-position distance to the athlete's reps with that of every sample
`bige generate --n 20` makes for the same preset (distance to the nearest of the athlete's reps,
the bundle's skeleton, pelvis-aligned, mean over frames and joint centres). The coaching video is
decoded back (frame count, H.264) and its render time per frame recorded.

    python benchmarks/coach_report.py [--bundle DIR] [--preset vasmed_025_035] [--data ../shared/data]

Writes benchmarks/results/coach.json and coach.md.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from results_io import save

from bige.runtime.bundle import Bundle
from bige.runtime.coach import CoachConfig, coach, corrected_motion, joint_distance, summary
from bige.runtime.constraints import load_preset
from bige.runtime.motion_io import read_motion
from bige.runtime.objective import Objective
from bige.runtime.render import RenderOptions, build_tracks, render
from bige.runtime.search import SearchConfig, search
from bige.runtime.video import mp4_video_codec


def decoded_frames(path: Path) -> int:
    capture = cv2.VideoCapture(str(path))
    count = 0
    while capture.read()[0]:
        count += 1
    return count


def coach_trial(path: Path, b: Bundle, preset: str, generated_q: np.ndarray, scratch: Path) -> dict:
    constraints = load_preset(preset)
    motion = read_motion(path)
    started = time.perf_counter()
    result = coach(motion, constraints, b, config=CoachConfig())
    seconds = time.perf_counter() - started
    report = summary(result, constraints)
    generated = joint_distance(generated_q, result.athlete_q, b.skeleton).min(axis=1)   # per sample
    video = scratch / f"{path.stem}.mp4"
    tracks = build_tracks([motion, corrected_motion(result)], [path.stem, "corrected"], b.skeleton, b,
                          constraints.muscle)
    rendered = render(tracks, b.skeleton, video, None,
                      RenderOptions(band=constraints.activation_band, muscle=constraints.muscle))
    return {
        "trial": path.as_posix().split("trials/", 1)[-1],
        "reps": len(result.spans),
        "coach_seconds": round(seconds, 1),
        "meets_constraints": all(result.after["met"].values()),
        "athlete_met_before": all(result.before["met"].values()),
        "candidates_meeting": result.candidates_met, "candidates": result.candidates,
        "likeness_weight": result.likeness_weight,
        "coach_distance_mm": round(1000 * result.distance_m, 1),
        "generate_min_distance_mm": round(1000 * float(generated.min()), 1),
        "generate_median_distance_mm": round(1000 * float(np.median(generated)), 1),
        "closer_than_every_generate_sample": bool(result.distance_m < generated.min()),
        "changes": report["changes"],
        "video": {"frames": rendered["frames"], "decoded_frames": decoded_frames(video),
                  "codec": mp4_video_codec(video), "size": rendered["size"],
                  "render_ms_per_frame": round(1000 * rendered["seconds_per_frame"], 1)},
    }


def markdown(report: dict) -> str:
    lines = ["# `bige coach` on every shared squat trial", "",
             f"Preset {report['preset']}; bundle {report['bundle']}; `bige generate --n "
             f"{report['generate_n']}` took {report['generate_seconds']} s. Distances: FK joint "
             "centres, mean over frames and joints, to the nearest of the athlete's reps.", "",
             "| trial | reps | meets constraints | coach distance (mm) | generate min / median (mm) | "
             "closer | coach s | video frames (decoded) | codec | render ms/frame |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in report["trials"]:
        v = r["video"]
        lines.append(f"| {r['trial']} | {r['reps']} | {'yes' if r['meets_constraints'] else 'NO'} | "
                     f"{r['coach_distance_mm']} | {r['generate_min_distance_mm']} / "
                     f"{r['generate_median_distance_mm']} | "
                     f"{'yes' if r['closer_than_every_generate_sample'] else 'NO'} | {r['coach_seconds']} | "
                     f"{v['frames']} ({v['decoded_frames']}) | {v['codec']} | {v['render_ms_per_frame']} |")
    lines += ["", "What changes (first trial):", ""] + [f"- {c}" for c in report["trials"][0]["changes"]]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bundle", type=Path, default=None)
    parser.add_argument("--preset", default="vasmed_025_035")
    parser.add_argument("--data", type=Path, default=Path("../shared/data"))
    parser.add_argument("--n", type=int, default=20)
    args = parser.parse_args()
    b = Bundle.open(args.bundle)
    constraints = load_preset(args.preset)
    started = time.perf_counter()
    samples, _ = search(b, Objective(constraints, bank=b.bank), args.n, SearchConfig())
    generate_seconds = time.perf_counter() - started
    generated_q = np.stack([s.q for s in samples]).astype(np.float64)
    report = {"preset": args.preset, "bundle": str(b.path), "generate_n": args.n,
              "generate_seconds": round(generate_seconds, 1), "trials": []}
    with tempfile.TemporaryDirectory() as scratch:
        # every squat trial of the shared data (both IK versions of nimble_subject4), no GRF files
        trials = sorted(p for p in args.data.glob("trials/**/*squat*.mot") if p.parent.name != "ID")
        for path in trials:
            row = coach_trial(path, b, args.preset, generated_q, Path(scratch))
            print(json.dumps({k: v for k, v in row.items() if k != "changes"}), flush=True)
            report["trials"].append(row)
    save("coach", report, markdown(report))


if __name__ == "__main__":
    main()
