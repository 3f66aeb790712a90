"""Why the band presets carry the weights they do: gradient guidance on one band preset with a few
weight overrides, each scored like tables.py (Table 3 columns closer to the held-out reference
than the unguided VQ-VAE samples, share inside the band, Table 3 means).

    python benchmarks/guidance_sweep.py --preset vasmed_015_025 --iterations 1000 --n 20 \
        --spec "" --spec "angular_velocity=0.02" --spec "angular_velocity=0.02;tilt_band=-40:-28"

A spec is `;`-separated `weight=value` overrides, or `tilt_band=low:high`. An empty spec is the
preset as shipped. Writes benchmarks/results/guidance_sweep_PRESET.json and .md, keeping the
runs of an earlier sweep with the same iterations and n (a spec run again replaces its old run).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from results_io import RESULTS, save
from tables import BANDS, TABLE3, closer_columns, in_band, motion_set, setting

from bige.runtime.constraints import Constraints, load_preset
from bige.runtime.metrics import evaluate
from bige.training.guide import GuideConfig, guide


def apply_spec(constraints: Constraints, spec: str) -> Constraints:
    for item in filter(None, (part.strip() for part in spec.split(";"))):
        key, value = item.split("=")
        if key == "tilt_band":
            low, high = (float(v) for v in value.split(":"))
            constraints = replace(constraints, tilt_band_deg=(low, high))
        else:
            constraints = constraints.with_weights(**{key: float(value)})
    return constraints


def run(preset: str, specs: list[str], models_dir: Path, dataset_dir: Path, iterations: int,
        n: int) -> dict:
    setup = setting(models_dir, dataset_dir, n)
    reference, unguided = setup.reference, setup.unguided
    band = BANDS[preset]
    report: dict = {"preset": preset, "iterations": iterations, "n": n, "runs": []}
    for spec in specs:
        constraints = apply_spec(load_preset(preset), spec)
        started = time.perf_counter()
        result = guide(setup.models, constraints, n, GuideConfig(iterations=iterations))
        guided = motion_set(result["q"], np.full(n, setup.duration), result["activations"])
        run_report: dict = {"spec": spec or "(preset)", "seconds": round(time.perf_counter() - started, 1),
                            "in_band": in_band(result["activations"], band)}
        for variant in ("paper", "corrected"):
            rows = {name: evaluate(ms, reference, variant, band)
                    for name, ms in (("Reference", reference), ("VQ-VAE", unguided), ("guided", guided))}
            run_report[variant] = {
                "closer": closer_columns(rows["guided"], rows["VQ-VAE"], rows["Reference"]),
                **{key: [round(rows[r][key]["mean"], 3) for r in ("Reference", "VQ-VAE", "guided")]
                   for key in TABLE3}}
        print(run_report, flush=True)
        report["runs"].append(run_report)
    return report


def markdown(report: dict) -> str:
    lines = [f"# Guidance weight sweep: {report['preset']}", "",
             f"{report['n']} gradient-guided samples, {report['iterations']} Adam iterations each; "
             "columns give Reference / VQ-VAE / guided means; 'closer' counts the Table 3 columns "
             "where guided is closer to Reference than VQ-VAE.", ""]
    for variant in ("paper", "corrected"):
        lines += [f"## {variant}", "", "| spec | in band | closer | " + " | ".join(TABLE3) + " |",
                  "|---" * (len(TABLE3) + 3) + "|"]
        for r in report["runs"]:
            cells = [" / ".join(f"{v:.3g}" for v in r[variant][key]) for key in TABLE3]
            lines.append(f"| {r['spec']} | {r['in_band']:.0%} | {r[variant]['closer']} | "
                         + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="vasmed_015_025", choices=sorted(BANDS))
    parser.add_argument("--spec", action="append", default=None)
    parser.add_argument("--models", type=Path, default=Path("cache/models"))
    parser.add_argument("--dataset", type=Path, default=Path("cache/dataset"))
    parser.add_argument("--iterations", type=int, default=1000)
    parser.add_argument("--n", type=int, default=20)
    args = parser.parse_args()
    report = run(args.preset, args.spec or [""], args.models, args.dataset, args.iterations, args.n)
    name = f"guidance_sweep_{args.preset}"
    earlier_path = RESULTS / f"{name}.json"
    if earlier_path.exists():
        earlier = json.loads(earlier_path.read_text())
        if (earlier["iterations"], earlier["n"]) == (report["iterations"], report["n"]):
            new = {r["spec"] for r in report["runs"]}
            report["runs"] = [r for r in earlier["runs"] if r["spec"] not in new] + report["runs"]
    save(name, report, markdown(report))


if __name__ == "__main__":
    main()
