"""Benchmark the CPU runtime against its targets; every ratio is measured side by side in this run.

1. Guided search: time to reach the objective the gradient reference (same models, same
   constraints, 3000 Adam iterations, this machine) finishes with, over the reference's wall time.
   Target <= 0.2.
2. onnxruntime pipeline (decoder + foot FK + surrogate): candidates per second and FLOP/s counted
   from the graph, over a numpy float32 GEMM measured now. Target >= 0.7.
3. Share of generation wall time outside onnxruntime. Target <= 0.1.
4. Peak resident memory of `bige generate --n 20`. Target <= 500 MB.
5. Surrogate time per frame against OpenSim static optimisation per frame (the activation cache).
6. Generation time against n (1, 5, 20, 80) and against frames per sample (64, 100, 160).

    python benchmarks/runtime_benchmark.py --bundle cache/bundle --models cache/models \
        --dataset cache/dataset [--quick] [--parts pipeline,search,memory,surrogate,scaling]

Writes benchmarks/results/runtime.json.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from results_io import RESULTS, save

from bige.runtime.bundle import Bundle
from bige.runtime.constraints import load_preset
from bige.runtime.objective import Objective
from bige.runtime.search import SearchConfig, search

PRESET = "vasmed_025_035"


def gemm_flops(threads: int, size: int = 1024, repeats: int = 10) -> float:
    """numpy float32 GEMM, FLOP/s (the machine's practical ceiling)."""
    from threadpoolctl import threadpool_limits

    a = np.random.default_rng(0).random((size, size), dtype=np.float32)
    b = np.random.default_rng(1).random((size, size), dtype=np.float32)
    with threadpool_limits(threads):
        a @ b
        started = time.perf_counter()
        for _ in range(repeats):
            a @ b
        seconds = time.perf_counter() - started
    return 2 * size**3 * repeats / seconds


def graph_flops(path: Path, batch: int, tokens: int) -> float:
    """Multiply-adds x 2 of the Conv, MatMul and Gemm nodes of an ONNX graph at a batch size
    (`tokens`: the length of the inputs' second axis)."""
    import onnx
    from onnx import shape_inference

    model = onnx.load(str(path))
    for value in model.graph.input:
        dims = value.type.tensor_type.shape.dim
        if dims and dims[0].dim_param:
            dims[0].dim_value = batch
        if len(dims) > 1 and dims[1].dim_param:
            dims[1].dim_value = tokens
    model = shape_inference.infer_shapes(model)
    shapes = {}
    for v in list(model.graph.value_info) + list(model.graph.input) + list(model.graph.output):
        shapes[v.name] = [d.dim_value for d in v.type.tensor_type.shape.dim]
    for init in model.graph.initializer:
        shapes[init.name] = list(init.dims)
    total = 0.0
    for node in model.graph.node:
        if node.op_type == "Conv":
            out = shapes.get(node.output[0])
            weight = shapes.get(node.input[1])
            if out and weight and all(out):
                total += 2 * np.prod(out) * np.prod(weight[1:])
        elif node.op_type in ("MatMul", "Gemm"):
            a, b = shapes.get(node.input[0]), shapes.get(node.input[1])
            out = shapes.get(node.output[0])
            if a and b and out and all(out) and all(a):
                total += 2 * np.prod(out) * a[-1]
    return float(total)


def bank_latents(bundle: Bundle, batch: int) -> np.ndarray:
    """(batch, L, D) code vectors of the training reps, repeated as needed."""
    return bundle.codebook[bundle.bank_codes[np.arange(batch) % len(bundle.bank_codes)]]


def pipeline_throughput(bundle: Bundle, batch: int = 64, repeats: int = 5) -> dict:
    latents = bank_latents(bundle, batch)
    bundle.evaluate(latents)
    started = time.perf_counter()
    for _ in range(repeats):
        bundle.evaluate(latents)
    seconds = (time.perf_counter() - started) / repeats
    flops = graph_flops(bundle.path / "pipeline.onnx", batch, bundle.tokens)
    return {"batch": batch, "candidates_per_s": batch / seconds, "graph_flop": flops,
            "flop_per_s": flops / seconds}


def pipeline_parts(bundle: Bundle, gemm: float, batch: int = 64, repeats: int = 5) -> dict:
    """Where the pipeline's time goes: the decoder and the surrogate graphs run on their own, each
    with its FLOP/s against the GEMM; the rest (foot FK, the objective's inputs) by difference."""
    latents = bank_latents(bundle, batch)
    x, _ = bundle.decode_latents(latents)
    runs = {"decoder": (lambda: bundle.decode_latents(latents), bundle.tokens),
            "surrogate": (lambda: bundle.activations(x), bundle.frames)}
    parts = {}
    for name, (call, length) in runs.items():
        call()
        started = time.perf_counter()
        for _ in range(repeats):
            call()
        seconds = (time.perf_counter() - started) / repeats
        flops = graph_flops(bundle.path / f"{name}.onnx", batch, length)
        parts[name] = {"ms": seconds * 1000, "graph_flop": flops, "flop_per_s": flops / seconds,
                       "ratio_to_gemm": flops / seconds / gemm}
    return parts


def gradient_reference(models: Path, dataset: Path, n: int, iterations: int) -> dict:
    import torch

    from bige.training.dataset import load_dataset
    from bige.training.guide import GuideConfig, Models, guide

    torch.set_num_threads(1)
    data = load_dataset(dataset)
    m = Models.load(models, data.arrays["q"][data.select("train")])
    result = guide(m, load_preset(PRESET), n, GuideConfig(iterations=iterations))
    return {"objective_mean": float(np.mean(result["objective"])), "wall_s": result["seconds"],
            "iterations": iterations, "n": n, "trace": result["trace"]}


def time_to_reach(bundle: Bundle, n: int, target: float, config: SearchConfig, budget_s: float) -> dict:
    """When the search's mean best objective first reaches `target`, and where it stands after
    `budget_s` (the target ratio times the gradient reference's wall time)."""
    objective = Objective(load_preset(PRESET), bank=bundle.bank)
    samples, timing = search(bundle, objective, n, config)
    curve = np.mean([s.trace for s in samples], axis=0)               # mean best per step
    stamps = np.array(timing["stamps_s"])
    reached = np.flatnonzero(curve <= target)
    within = np.flatnonzero(stamps <= budget_s)
    return {"final_objective_mean": float(np.mean([s.objective for s in samples])),
            "wall_s": timing["wall_s"],
            "time_to_target_s": float(stamps[reached[0]]) if reached.size else None,
            "budget_s": budget_s,
            "objective_at_budget": float(curve[within[-1]]) if within.size else None,
            "outside_onnxruntime_share": timing["outside_onnxruntime_share"],
            "candidates": timing["candidates"]}


def peak_memory_of_generate(bundle: Path, n: int) -> float:
    with tempfile.TemporaryDirectory() as out:
        before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
        subprocess.run([sys.executable, "-m", "bige.runtime.cli", "generate", "--bundle", str(bundle),
                        "--n", str(n), "--out", out], check=True, capture_output=True)
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return max(peak, before) / 1024.0                                  # kB -> MB (Linux)


def surrogate_vs_static_optimisation(bundle: Bundle, dataset: Path) -> dict:
    frames = bundle.frames
    x = bundle.normalise(np.zeros((1, frames, 33), dtype=np.float32))
    bundle.activations(x)
    started = time.perf_counter()
    for _ in range(20):
        bundle.activations(x)
    per_frame = (time.perf_counter() - started) / 20 / frames
    infos = [json.loads(p.read_text()) for p in (dataset / "activations").glob("*.json")]
    so = sum(i["seconds"] for i in infos) / max(1, sum(i["frames"] for i in infos))
    return {"surrogate_s_per_frame": per_frame, "static_optimisation_s_per_frame": so,
            "ratio_so_over_surrogate": so / per_frame}


def scaling(bundle: Bundle, config: SearchConfig, models: Path) -> dict:
    """Search wall time against n, and pipeline time per candidate against frames per sample. A
    bundle's graphs hold one length, so the pipeline is exported anew, from the same checkpoints,
    at 64, 100 and 160 frames."""
    import onnxruntime as ort

    from bige.export.bundle import export_pipeline
    from bige.training.train_surrogate import load_surrogate
    from bige.training.train_vqvae import load_vqvae

    objective = Objective(load_preset(PRESET), bank=bundle.bank)
    by_n = {}
    for n in (1, 5, 20, 80):
        _, timing = search(bundle, objective, n, config)
        by_n[n] = round(timing["wall_s"], 2)
    vqvae, norm, _ = load_vqvae(models / "vqvae.pt")
    surrogate, _ = load_surrogate(models / "surrogate.pt")
    options = ort.SessionOptions()
    options.intra_op_num_threads, options.inter_op_num_threads = 1, 1
    by_frames = {}
    with tempfile.TemporaryDirectory() as folder:
        for tokens in (16, 25, 40):
            path = Path(folder) / f"pipeline_{tokens}.onnx"
            _, params = export_pipeline(vqvae, surrogate, norm, bundle.skeleton, tokens, path)
            session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
            codes = np.random.default_rng(0).integers(0, len(bundle.codebook), (64, tokens))
            feed = {"latents": bundle.codebook[codes].astype(np.float32),
                    "params": params.astype(np.float32)}
            session.run(None, feed)
            started = time.perf_counter()
            for _ in range(3):
                session.run(None, feed)
            by_frames[tokens * 4] = round((time.perf_counter() - started) / 3 / 64 * 1000, 3)
    return {"generate_wall_s_by_n": by_n, "pipeline_ms_per_candidate_by_frames": by_frames}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bundle", type=Path, default=Path("cache/bundle"))
    parser.add_argument("--models", type=Path, default=Path("cache/models"))
    parser.add_argument("--dataset", type=Path, default=Path("cache/dataset"))
    parser.add_argument("--quick", action="store_true", help="300 gradient iterations")
    parser.add_argument("--parts", default="pipeline,search,memory,surrogate,scaling",
                        help="which parts to run (the other figures of an earlier run are kept)")
    args = parser.parse_args()
    parts = set(args.parts.split(","))
    bundle = Bundle.open(args.bundle, threads=1)
    config = SearchConfig()
    iterations = 300 if args.quick else 3000
    earlier = RESULTS / "runtime.json"
    report: dict = json.loads(earlier.read_text()) if earlier.exists() else {}
    report |= {"machine": {"cpus": __import__("os").cpu_count()}, "preset": PRESET}

    def pipeline() -> None:
        gemm = gemm_flops(1)
        throughput = pipeline_throughput(bundle)
        report["pipeline"] = throughput | {"gemm_flop_per_s_1_thread": gemm,
                                           "ratio_to_gemm": throughput["flop_per_s"] / gemm}
        parts_ms = pipeline_parts(bundle, gemm)
        rest = 64 / throughput["candidates_per_s"] * 1000 - sum(p["ms"] for p in parts_ms.values())
        report["pipeline"]["parts"] = parts_ms | {"rest_ms": rest}

    def search_vs_gradient() -> None:
        reference = gradient_reference(args.models, args.dataset, 20, iterations)
        reached = time_to_reach(bundle, 20, reference["objective_mean"], config, 0.2 * reference["wall_s"])
        # the other way round: when gradient guidance (mean objective per Adam step, steps of
        # equal cost) first reaches what the search finishes with
        trace = np.array(reference.pop("trace"))
        better = np.flatnonzero(trace <= reached["final_objective_mean"])
        reference["time_to_search_final_s"] = (
            float((better[0] + 1) * reference["wall_s"] / len(trace)) if better.size else None)
        report["search_vs_gradient"] = {
            "gradient": reference, "search": reached,
            "ratio": (reached["time_to_target_s"] / reference["wall_s"]
                      if reached["time_to_target_s"] is not None else None)}
        report["outside_onnxruntime_share"] = reached["outside_onnxruntime_share"]

    runs = {
        "pipeline": pipeline,
        "search": search_vs_gradient,
        "memory": lambda: report.update(peak_rss_mb_generate_n20=peak_memory_of_generate(args.bundle, 20)),
        "surrogate": lambda: report.update(
            surrogate_vs_static_optimisation=surrogate_vs_static_optimisation(bundle, args.dataset)),
        "scaling": lambda: report.update(scaling=scaling(bundle, config, args.models)),
    }
    for name, run in runs.items():
        if name in parts:
            run()
            save("runtime", report)     # after every part: a later failure keeps these figures
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
