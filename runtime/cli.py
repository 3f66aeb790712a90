"""The `bige` command. Each command is a few lines over a library function; heavy imports are
deferred into the commands so `bige --help` stays instant. Errors bige can explain (BigeError,
file-system errors) print one line and exit with code 2, never a traceback."""

from __future__ import annotations

import json
import logging
import sys
from pathlib import Path

import click

from .errors import BigeError


class _Group(click.Group):
    """A click group that turns explainable errors into one line and exit code 2."""

    def invoke(self, ctx: click.Context) -> object:
        try:
            return super().invoke(ctx)
        except BigeError as err:
            click.echo(f"bige: error: {err}", err=True)
            ctx.exit(2)
        except OSError as err:
            where = f"{err.filename}: " if err.filename else ""
            click.echo(f"bige: error: {where}{err.strerror or err}", err=True)
            ctx.exit(2)


def _setup_logging(verbose: bool) -> None:
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("bige: %(levelname)s: %(message)s"))
    logger = logging.getLogger("bige")
    logger.handlers[:] = [handler]
    logger.setLevel(logging.INFO if verbose else logging.WARNING)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.option("-v", "--verbose", is_flag=True, help="Log what is being done.")
@click.version_option(package_name="bige")
def main(verbose: bool) -> None:
    """bige: biomechanics-informed generation of squats, on the CPU.

    \b
    Examples:
      bige segment trial.mot --out reps --json
      bige fk squat.mot --out squat_fk.npz
      bige train dataset ../shared/data/trials/* --out cache/dataset
    """
    _setup_logging(verbose)


_units = [
    click.option("--in-degrees", "in_degrees", flag_value=True, default=None,
                 help="Read rotations as degrees whatever the header says (or does not say)."),
    click.option("--in-radians", "in_degrees", flag_value=False,
                 help="Read rotations as radians whatever the header says."),
]


def _with_units(f):  # type: ignore[no-untyped-def]
    for option in reversed(_units):
        f = option(f)
    return f


@main.command(epilog="""\b
Example:
  bige segment squats1.mot --out reps --json
  -> reps/squats1_rep1.mot ... and {"reps": [{"start": 0.32, "end": 1.49, "file": ...}, ...]}""")
@click.argument("trial", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", "out", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Folder for one .mot per repetition.")
@click.option("--json", "as_json", is_flag=True, help="Print the reps as JSON.")
@_with_units
def segment(trial: Path, out: Path, as_json: bool, in_degrees: bool | None) -> None:
    """Find the repetitions of a squat or sit-to-stand TRIAL and write one .mot per rep."""
    from .motion_io import read_motion, write_motion
    from .segment import find_reps

    motion = read_motion(trial, in_degrees=in_degrees)
    reps = find_reps(motion)
    if not reps:
        raise BigeError(f"{trial}: no squat or sit-to-stand repetition found")
    listed = []
    for number, rep in enumerate(reps, start=1):
        path = out / f"{trial.stem}_rep{number}.mot"
        part = motion.between(rep.start, rep.end).with_(name=path.stem)
        write_motion(part, path)
        listed.append({"start": round(rep.start, 4), "end": round(rep.end, 4), "file": str(path),
                       "peak": round(rep.peak, 4), "depth_deg": round(rep.depth_deg, 1)})
    if as_json:
        click.echo(json.dumps({"reps": listed}, indent=1))
    else:
        for number, rep in enumerate(listed, start=1):
            click.echo(f"rep {number}: {rep['start']:6.2f}-{rep['end']:6.2f} s  "
                       f"knee {rep['depth_deg']:5.1f} deg  -> {rep['file']}")


@main.command(epilog="""\b
Example:
  bige fk squat.mot --out squat_fk.npz
  bige fk squat.mot --model subject_scaled.osim --out squat_fk.npz""")
@click.argument("motion_file", metavar="MOTION.mot", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--model", type=click.Path(dir_okay=False, path_type=Path),
              help="OpenSim model (.osim) [default: the generic LaiUhlrich2022 skeleton].")
@click.option("--out", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Output .npz: time, bodies, positions, joint centres, foot points, COM.")
@_with_units
def fk(motion_file: Path, model: Path | None, out: Path, in_degrees: bool | None) -> None:
    """Forward kinematics of a motion: every body, joint centre and foot point in the ground frame."""
    from .kinematics import save_fk
    from .motion_io import read_motion
    from .skeleton import load_skeleton

    motion = read_motion(motion_file, in_degrees=in_degrees)
    skeleton = load_skeleton(model)
    save_fk(out, motion, skeleton)
    click.echo(f"{motion.n_frames} frames x {len(skeleton.bodies)} bodies, "
               f"{len(skeleton.contacts)} foot points -> {out}")


@main.group(cls=_Group, epilog="""\b
Example:
  bige train dataset ../shared/data/trials/* --out cache/dataset""")
def train() -> None:
    """Build datasets and train models (model training needs: pip install 'bige[train]')."""


@train.command("dataset", epilog="""\b
Example:
  bige train dataset ../shared/data/trials/* --out cache/dataset --holdout opencap-processing_squat
  (each SOURCE is an OpenCap session folder or a folder of one subject's trial .mot files)""")
@click.argument("sources", nargs=-1, required=True,
                type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--out", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Cache folder for reps.npz and manifest.json.")
@click.option("--frames", default=100, show_default=True, help="Frames per rep (multiple of 4).")
@click.option("--holdout", multiple=True, help="Subject(s) for the test split "
              "[default: the last subject by name].")
@click.option("--no-mirror", is_flag=True, help="Do not add mirrored copies.")
def train_dataset(sources: tuple[Path, ...], out: Path, frames: int, holdout: tuple[str, ...],
                  no_mirror: bool) -> None:
    """Cut squat and sit-to-stand trials into reps of a fixed length, split by subject."""
    from bige.training.dataset import DatasetConfig, build_dataset

    config = DatasetConfig(n_frames=frames, holdout=holdout, mirror=not no_mirror)
    manifest = build_dataset(list(sources), out, config)
    click.echo(f"{manifest['n_reps']} reps ({config.n_frames} frames each) -> {out}")
    for subject, counts in manifest["counts"].items():
        click.echo(f"  {subject}: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))


@train.command("activations", epilog="""\b
Example:
  bige train activations cache/dataset --generic-model ../shared/data/models/LaiUhlrich2022.osim
  (resumable: reps already in cache/dataset/activations/ are not recomputed)""")
@click.argument("dataset", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--generic-model", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Model for subjects without a scaled model (LaiUhlrich2022.osim).")
@click.option("--physiology/--no-physiology", default=False, show_default=True,
              help="Static optimisation with muscle force-length-velocity (off matches OpenCap's "
                   "muscle-driven amplitudes better).")
@click.option("--jobs", default=2, show_default=True, help="Reps optimised in parallel.")
def train_activations(dataset: Path, generic_model: Path, physiology: bool, jobs: int) -> None:
    """Muscle activations for every rep of a dataset by OpenSim static optimisation."""
    from .errors import require

    require("opensim", "opensim")
    from bige.training.activations import build_activations, plan

    total = len(plan(dataset, generic_model, physiology))
    done = [0]

    def progress(info: dict) -> None:
        done[0] += 1
        flag = "  FLAGGED" if info["flagged"] else ""
        click.echo(f"[{done[0]}] {info['key']}: {info['seconds']:.0f} s, GRF {info['grf']}, "
                   f"residual {info['peak_residual_force_n']:.0f} N / "
                   f"{info['peak_residual_moment_nm']:.0f} N m, reserve "
                   f"{info['peak_reserve_nm']:.1f} N m{flag}", err=False)

    click.echo(f"{total} reps in the dataset need static optimisation")
    summary = build_activations(dataset, generic_model, physiology, jobs, progress)
    click.echo(json.dumps(summary, indent=1))


@train.command("vqvae", epilog="""\b
Example:
  bige train vqvae --dataset cache/dataset --out cache/models
  torchrun --nproc_per_node 2 -m bige.training.train_vqvae --dataset cache/dataset --out cache/models""")
@click.option("--dataset", required=True, type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--out", required=True, type=click.Path(file_okay=False, path_type=Path))
@click.option("--iterations", default=6000, show_default=True)
@click.option("--resume", is_flag=True, help="Continue from OUT/vqvae.pt.")
def train_vqvae(dataset: Path, out: Path, iterations: int, resume: bool) -> None:
    """Train the VQ-VAE over joint kinematics (checkpoints in OUT/vqvae.pt)."""
    from .errors import require

    require("torch", "train")
    from bige.training.train_vqvae import TrainConfig, train

    logging.getLogger("bige").setLevel(logging.INFO)
    metrics = train(dataset, out, TrainConfig(iterations=iterations), resume=resume)
    click.echo(json.dumps(metrics))


@train.command("surrogate", epilog="""\b
Example:
  bige train surrogate --dataset cache/dataset --vqvae cache/models/vqvae.pt --out cache/models""")
@click.option("--dataset", required=True, type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--vqvae", required=True, type=click.Path(exists=True, dir_okay=False, path_type=Path),
              help="The VQ-VAE checkpoint (its normalisation is shared).")
@click.option("--out", required=True, type=click.Path(file_okay=False, path_type=Path))
@click.option("--epochs", default=400, show_default=True)
def train_surrogate_command(dataset: Path, vqvae: Path, out: Path, epochs: int) -> None:
    """Train the muscle surrogate on the dataset's activations (OUT/surrogate.pt)."""
    from .errors import require

    require("torch", "train")
    from bige.training.train_surrogate import SurrogateTrainConfig, train_surrogate

    logging.getLogger("bige").setLevel(logging.INFO)
    report = train_surrogate(dataset, vqvae, out, SurrogateTrainConfig(epochs=epochs))
    click.echo(json.dumps(report, indent=1))


# ---------------------------------------------------------------- the runtime's main job

_constraint_options = [
    click.option("--preset", default=None, help="A shipped preset (bige presets) "
                 "[default: vasmed_025_035]."),
    click.option("--constraints", "constraints_file", type=click.Path(dir_okay=False, path_type=Path),
                 default=None, help="A constraints TOML file (instead of --preset)."),
]


def _with_constraints(f):  # type: ignore[no-untyped-def]
    for option in reversed(_constraint_options):
        f = option(f)
    return f


def _load_constraints(preset: str | None, constraints_file: Path | None):  # type: ignore[no-untyped-def]
    from .constraints import load_constraints, load_preset

    if preset and constraints_file:
        raise BigeError("give either --preset or --constraints, not both")
    return load_constraints(constraints_file) if constraints_file else load_preset(preset or "vasmed_025_035")


@main.command(epilog="""\b
Example:
  bige presets""")
def presets() -> None:
    """List the shipped constraint presets."""
    from .constraints import presets as shipped

    for name, c in shipped().items():
        extra = f", knee >= {c.depth_min_deg:g} deg" if c.depth_min_deg else ""
        click.echo(f"{name:18s} {c.muscle} in [{c.activation_band[0]:g}, {c.activation_band[1]:g}]"
                   f"{extra}: {c.description}")


@main.command(epilog="""\b
Example:
  bige info                 (the embedded default bundle)
  bige info cache/bundle""")
@click.argument("bundle", required=False, type=click.Path(file_okay=False, path_type=Path))
def info(bundle: Path | None) -> None:
    """Describe a model bundle (the embedded default without an argument)."""
    from .bundle import Bundle

    b = Bundle.open(bundle)
    m = b.manifest
    click.echo(f"bundle {b.path}")
    v = m["versions"]
    click.echo(f"  format {m['format_version']}, bige {v['bige']}, torch {v['torch']}, opset {v['opset']}")
    click.echo(f"  {m['frames']} frames = {m['tokens']} tokens x {m['codes']} codes of dim {m['code_dim']}; "
               f"duration {m['duration']['median_s']:.2f} s (median rep)")
    click.echo(f"  trained on {m['training_data']['n_reps']} reps; held out: "
               f"{', '.join(m['training_data']['holdout'])}")
    source = m["training_data"].get("activation_source") or {}
    if source:
        click.echo(f"  activations: {source.get('method')}, muscle physiology "
                   f"{'on' if source.get('muscle_physiology') else 'off'}")
    report = m["models"].get("surrogate_report") or {}
    if report:
        click.echo(f"  surrogate on held-out reps: mean R2 over 80 muscles {report['mean_r2_all80']}")
    for name, digest in m["files"].items():
        click.echo(f"  {name:24s} {digest[:16]}  {(b.path / name).stat().st_size / 1e6:6.2f} MB")


@main.command(epilog="""\b
Example:
  bige generate --preset vasmed_035_045 --n 20 --out samples
  bige generate --constraints my_squat.toml --n 5 --seed 3 --threads 2 --out samples""")
@click.option("--bundle", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Model bundle [default: the embedded one].")
@_with_constraints
@click.option("--n", "count", default=20, show_default=True, help="Samples to generate.")
@click.option("--seed", default=0, show_default=True)
@click.option("--out", required=True, type=click.Path(file_okay=False, path_type=Path))
@click.option("--threads", default=1, show_default=True, help="onnxruntime threads.")
@click.option("--method", type=click.Choice(["cma", "categorical"]), default="cma", show_default=True)
@click.option("--generations", default=40, show_default=True, help="CMA-ES generations.")
def generate(bundle: Path | None, preset: str | None, constraints_file: Path | None, count: int,
             seed: int, out: Path, threads: int, method: str, generations: int) -> None:
    """Guided search for squats that meet the constraints; writes .mot files and scores.json."""
    import numpy as np

    from .bundle import Bundle
    from .generate import write_samples
    from .objective import Objective
    from .search import SearchConfig, search

    constraints = _load_constraints(preset, constraints_file)
    b = Bundle.open(bundle, threads=threads)
    config = SearchConfig(method=method, generations=generations, seed=seed)
    objective = Objective(constraints, bank=b.bank)
    with click.progressbar(length=config.generations + config.refine_steps, label="searching",
                           file=sys.stderr) as bar:
        last = [0]

        def progress(done: int, total: int) -> None:
            bar.update(done - last[0])
            last[0] = done

        samples, timing = search(b, objective, count, config, progress=progress)
    per_sample = [{"objective": s.objective, "terms": s.terms, "met": s.met, "trace": s.trace,
                   "codes": s.codes.tolist()} for s in samples]
    scores = write_samples(out, np.stack([s.q for s in samples]), np.stack([s.activations for s in samples]),
                           b.duration, constraints, per_sample,
                           {"search": {"method": method, "generations": generations, "seed": seed,
                                       "threads": threads, **{k: round(v, 3) if isinstance(v, float) else v
                                                              for k, v in timing.items()
                                                              if k != "stamps_s"}},
                            "bundle": str(b.path)})
    summary = scores["summary"]
    click.echo(f"{summary['n']} samples -> {out}  ({timing['wall_s']:.1f} s)")
    click.echo(f"  constraints met: {summary['all_constraints_met']}/{summary['n']}  "
               f"({constraints.muscle} in [{constraints.activation_band[0]:g}, "
               f"{constraints.activation_band[1]:g}]: {summary['activation_band_met']}/{summary['n']})")
    for row in scores["samples"][:5]:
        t3 = row["table3"]
        click.echo(f"  {row['file']}: objective {row['objective']:.3f}, "
                   f"tilt {t3['pelvis_tilt_deg']:.1f} deg, asymmetry {t3['asymmetry_deg']:.1f} deg, "
                   f"constraint {t3['constraint']:.3f}, met {all(row['met'].values())}")
    if summary["n"] > 5:
        click.echo(f"  ... (all {summary['n']} in {out / 'scores.json'})")


@main.command("export", epilog="""\b
Example:
  bige export --checkpoints cache/models --dataset cache/dataset --out cache/bundle""")
@click.option("--checkpoints", required=True, type=click.Path(exists=True, file_okay=False, path_type=Path),
              help="Folder with vqvae.pt and surrogate.pt.")
@click.option("--dataset", required=True, type=click.Path(exists=True, file_okay=False, path_type=Path),
              help="The dataset they were trained on (proximity bank, summary).")
@click.option("--out", required=True, type=click.Path(file_okay=False, path_type=Path))
@click.option("--model", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
              help="OpenSim model for the bundle's skeleton [default: generic LaiUhlrich2022].")
def export_command(checkpoints: Path, dataset: Path, out: Path, model: Path | None) -> None:
    """Export trained models to an ONNX bundle the runtime reads without torch."""
    from .errors import require

    require("torch", "train")
    require("onnx", "train")
    from bige.export.bundle import export_bundle

    from .skeleton import load_skeleton

    manifest = export_bundle(checkpoints, dataset, out, load_skeleton(model))
    click.echo(f"bundle -> {out} ({len(manifest['files'])} files, "
               f"{sum((out / f).stat().st_size for f in manifest['files']) / 1e6:.1f} MB)")


@train.command("guide", epilog="""\b
Example:
  bige train guide --models cache/models --dataset cache/dataset --preset vasmed_035_045 --out guided""")
@click.option("--models", required=True, type=click.Path(exists=True, file_okay=False, path_type=Path),
              help="Folder with vqvae.pt and surrogate.pt.")
@click.option("--dataset", required=True, type=click.Path(exists=True, file_okay=False, path_type=Path))
@_with_constraints
@click.option("--n", "count", default=20, show_default=True)
@click.option("--iterations", default=3000, show_default=True)
@click.option("--lr", default=0.01, show_default=True)
@click.option("--schedule", is_flag=True, help="The supplementary's warm-up / ramp / cool-down.")
@click.option("--seed", default=0, show_default=True)
@click.option("--out", required=True, type=click.Path(file_okay=False, path_type=Path))
def train_guide(models: Path, dataset: Path, preset: str | None, constraints_file: Path | None,
                count: int, iterations: int, lr: float, schedule: bool, seed: int, out: Path) -> None:
    """Gradient guidance (the paper's method, PyTorch): the reference for the CPU search."""
    import numpy as np

    from .errors import require

    require("torch", "train")
    from bige.training.dataset import load_dataset
    from bige.training.guide import GuideConfig, Models, guide

    from .generate import write_samples

    constraints = _load_constraints(preset, constraints_file)
    data = load_dataset(dataset)
    m = Models.load(models, data.arrays["q"][data.select("train")])
    result = guide(m, constraints, count, GuideConfig(iterations=iterations, lr=lr, schedule=schedule,
                                                      seed=seed))
    from .objective import Candidates, Objective

    met = Objective(constraints).met(Candidates(result["q"], result["contacts"], result["activations"]))
    per_sample = [{"objective": float(result["objective"][i]),
                   "terms": {k: float(v[i]) for k, v in result["terms"].items()},
                   "met": {k: bool(v[i]) for k, v in met.items()}, "trace": result["trace"][::10]}
                  for i in range(count)]
    duration = float(np.median(data.arrays["duration"][data.select("train")]))
    scores = write_samples(out, result["q"], result["activations"], duration, constraints, per_sample,
                           {"guidance": {"iterations": iterations, "lr": lr, "schedule": schedule,
                                         "seed": seed, "wall_s": round(result["seconds"], 1)}})
    s = scores["summary"]
    click.echo(f"{s['n']} guided samples -> {out} ({result['seconds']:.0f} s); "
               f"activation band met {s['activation_band_met']}/{s['n']}")


@main.command(epilog="""\b
Example:
  bige segment trial.mot --out reference
  bige generate --preset vasmed_025_035 --out samples
  bige evaluate samples --reference reference --variant corrected --json""")
@click.argument("generated", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--reference", required=True, type=click.Path(exists=True, file_okay=False, path_type=Path),
              help="Folder of real reps (.mot) to compare with.")
@click.option("--variant", type=click.Choice(["paper", "corrected"]), default="corrected", show_default=True)
@click.option("--bundle", type=click.Path(file_okay=False, path_type=Path), default=None)
@_with_constraints
@click.option("--json", "as_json", is_flag=True)
def evaluate(generated: Path, reference: Path, variant: str, bundle: Path | None, preset: str | None,
             constraints_file: Path | None, as_json: bool) -> None:
    """Tables 2 and 3 of the paper for GENERATED motions against REFERENCE reps."""
    from .bundle import Bundle
    from .evaluate import load_motion_set
    from .metrics import evaluate as figures

    constraints = _load_constraints(preset, constraints_file)
    b = Bundle.open(bundle)
    gen, _ = load_motion_set(generated, b)
    ref, _ = load_motion_set(reference, b)
    table = figures(gen, ref, variant, constraints.activation_band, constraints.muscle)
    if as_json:
        click.echo(json.dumps(table, indent=1))
        return
    click.echo(f"{len(gen.q)} generated vs {len(ref.q)} reference motions ({variant} variant)")
    for key, value in table.items():
        click.echo(f"  {key:16s} {value['mean']:10.4f} +- {value['std']:.4f}")


@main.command(epilog="""\b
Example:
  bige score squats1.mot --preset deep_symmetric
  bige score rep.mot --json""")
@click.argument("motion_file", metavar="MOTION.mot", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--bundle", type=click.Path(file_okay=False, path_type=Path), default=None)
@_with_constraints
@click.option("--json", "as_json", is_flag=True)
@_with_units
def score(motion_file: Path, bundle: Path | None, preset: str | None, constraints_file: Path | None,
          as_json: bool, in_degrees: bool | None) -> None:
    """How an athlete's squat meets each constraint (per rep when the file holds several)."""
    from .scoring import score_motion

    constraints = _load_constraints(preset, constraints_file)
    result = score_motion(motion_file, constraints, bundle, in_degrees)
    if as_json:
        click.echo(json.dumps(result, indent=1))
        return
    click.echo(f"{motion_file}: {len(result['reps'])} rep(s), constraints {constraints.name}")
    for rep in result["reps"]:
        met = ", ".join(f"{k} {'yes' if v else 'NO'}" for k, v in rep["met"].items())
        click.echo(f"  rep {rep['rep']} ({rep['start']:.2f}-{rep['end']:.2f} s): knee "
                   f"{rep['knee_depth_deg']:.0f} deg, {constraints.muscle} peak "
                   f"{rep['peak_activation'][0]:.2f}/{rep['peak_activation'][1]:.2f} (R/L), "
                   f"asymmetry {rep['table3']['asymmetry_deg']:.1f} deg, "
                   f"objective {rep['objective']:.2f}; {met}")


# ---------------------------------------------------------------- videos and coaching

_video_options = [
    click.option("--video", type=click.Path(dir_okay=False, path_type=Path), default=None,
                 help="The athlete's own video, to draw the skeletons on (needs --camera)."),
    click.option("--camera", type=click.Path(dir_okay=False, path_type=Path), default=None,
                 help="Its calibration: OpenCap's cameraIntrinsicsExtrinsics.pickle, or JSON."),
    click.option("--placement", default="backWall", show_default=True,
                 type=click.Choice(["backWall", "backWall_upsideDown", "ground", "none"]),
                 help="Where OpenCap's checkerboard stood (fixes the world-frame rotation)."),
    click.option("--video-offset", default=0.0, show_default=True,
                 help="Seconds to add to the motion's time to find the video frame."),
    click.option("--model", type=click.Path(dir_okay=False, path_type=Path), default=None,
                 help="The subject's scaled OpenSim model for FK [default: the bundle's skeleton]."),
]


def _with_video(f):  # type: ignore[no-untyped-def]
    for option in reversed(_video_options):
        f = option(f)
    return f


def _open_video(video: Path | None, camera: Path | None, placement: str, offset: float):  # type: ignore[no-untyped-def]
    from .camera import load_camera
    from .video import VideoSource

    if (video is None) != (camera is None):   # render checks too; here coach fails before its search
        raise BigeError("--video and --camera go together")
    if video is None:
        return None, None
    return VideoSource(video, offset), load_camera(camera, placement)


class _Progress:
    """A click progress bar opened on the first report, when the total is known."""

    def __init__(self, label: str) -> None:
        self.label, self.bar, self.done = label, None, 0

    def __call__(self, done: int, total: int) -> None:
        if self.bar is None:
            self.bar = click.progressbar(length=total, label=self.label, file=sys.stderr)
            self.bar.__enter__()
        self.bar.update(done - self.done)
        self.done = done
        if done == total:
            self.bar.__exit__(None, None, None)


@main.command(epilog="""\b
Examples:
  bige render squats1.mot samples/sample_000.mot --out overlay.mp4 --sheet overlay.png
  bige render squats1.mot target.mot --video cam0.mp4 --camera cameraIntrinsicsExtrinsics.pickle \\
      --slow 0.5 --out overlay.mp4
The first motion is the athlete (solid), the others are targets (translucent ghosts).""")
@click.argument("motions", metavar="MOTION.mot [MORE.mot ...]", nargs=-1, required=True,
                type=click.Path(dir_okay=False, path_type=Path))
@click.option("--bundle", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Model bundle for the activation bars [default: the embedded one].")
@_with_constraints
@_with_video
@click.option("--views", default="side,front", show_default=True,
              help="Comma-separated views: side, front (empty for the video panel only).")
@click.option("--slow", default=1.0, show_default=True, help="Playback speed (0.5 = half speed).")
@click.option("--fps", default=30.0, show_default=True)
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Output video (.mp4, H.264).")
@click.option("--sheet", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Contact sheet PNG: key frames at 0, 25, 50, 75, 100 %% of the squat cycle.")
@_with_units
def render(motions: tuple[Path, ...], bundle: Path | None, preset: str | None, constraints_file: Path | None,
           video: Path | None, camera: Path | None, placement: str, video_offset: float, model: Path | None,
           views: str, slow: float, fps: float, out: Path | None, sheet: Path | None,
           in_degrees: bool | None) -> None:
    """Overlay video of one or more motions: skeletons, angles and activation bars."""
    from .bundle import Bundle
    from .motion_io import read_motion
    from .render import RenderOptions, build_tracks
    from .render import render as render_scene
    from .skeleton import load_skeleton

    if out is not None and out.suffix.lower() != ".mp4":
        raise BigeError(f"{out}: the video is written as MP4; name it .mp4")
    constraints = _load_constraints(preset, constraints_file)
    options = RenderOptions(tuple(v for v in views.split(",") if v), slow, fps, constraints.muscle,
                            constraints.activation_band)
    source, cam = _open_video(video, camera, placement, video_offset)
    b = Bundle.open(bundle)
    skeleton = load_skeleton(model) if model else b.skeleton
    loaded = [read_motion(m, in_degrees=in_degrees) for m in motions]
    tracks = build_tracks(loaded, [m.stem for m in motions], skeleton, b, constraints.muscle)
    result = render_scene(tracks, skeleton, out, sheet, options, source, cam,
                          progress=_Progress("rendering"))
    if out is not None:
        click.echo(f"{result['frames']} frames {result['size'][0]}x{result['size'][1]} at {fps:g} fps "
                   f"({result['duration_s']:.1f} s, {result['codec']}) -> {out}")
    if sheet is not None:
        click.echo(f"contact sheet -> {sheet}")


@main.command(epilog="""\b
Examples:
  bige coach squats1.mot --preset vasmed_035_045 --out coaching
  bige coach squats1.mot --model subject_scaled.osim --video cam0.mp4 \\
      --camera cameraIntrinsicsExtrinsics.pickle --out coaching
Writes corrected.mot, corrected_activations.sto, coach.json, coach.txt, overlay.mp4, overlay.png.""")
@click.argument("athlete", metavar="ATHLETE.mot", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--bundle", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Model bundle [default: the embedded one].")
@_with_constraints
@_with_video
@click.option("--out", required=True, type=click.Path(file_okay=False, path_type=Path))
@click.option("--per-rep", default=3, show_default=True, help="Search candidates per athlete rep.")
@click.option("--likeness", default=1500.0, show_default=True,
              help="Weight of the pull toward the athlete's own squat (per m^2 of coordinate change).")
@click.option("--generations", default=30, show_default=True, help="CMA-ES generations.")
@click.option("--seed", default=0, show_default=True)
@click.option("--threads", default=1, show_default=True, help="onnxruntime threads.")
@click.option("--no-video", is_flag=True, help="Skip the overlay video and contact sheet.")
@_with_units
def coach(athlete: Path, bundle: Path | None, preset: str | None, constraints_file: Path | None,
          video: Path | None, camera: Path | None, placement: str, video_offset: float, model: Path | None,
          out: Path, per_rep: int, likeness: float, generations: int, seed: int, threads: int,
          no_video: bool, in_degrees: bool | None) -> None:
    """Correct an athlete's squat: the smallest change that meets the constraints."""
    from .bundle import Bundle
    from .coach import CoachConfig, corrected_motion, summary, summary_text
    from .coach import coach as run_coach
    from .motion_io import atomic_write_text, read_motion, write_activations, write_motion
    from .render import RenderOptions, build_tracks
    from .render import render as render_scene
    from .search import SearchConfig
    from .skeleton import load_skeleton

    constraints = _load_constraints(preset, constraints_file)
    source, cam = _open_video(video, camera, placement, video_offset)
    motion = read_motion(athlete, in_degrees=in_degrees)
    b = Bundle.open(bundle, threads=threads)
    skeleton = load_skeleton(model) if model else None
    config = CoachConfig(per_rep=per_rep, likeness=likeness,
                         search=SearchConfig(generations=generations, seed=seed))
    result = run_coach(motion, constraints, b, skeleton, config)
    report = summary(result, constraints)
    report["file"], report["constraints"] = str(athlete), constraints.name
    corrected = corrected_motion(result)
    write_motion(corrected, out / "corrected.mot")
    write_activations(out / "corrected_activations.sto", corrected.time, result.corrected.activations)
    atomic_write_text(out / "coach.json", json.dumps(report, indent=1) + "\n")
    text = summary_text(report, athlete.name)
    atomic_write_text(out / "coach.txt", text)
    if not no_video:
        body = skeleton or b.skeleton
        tracks = build_tracks([motion, corrected], [athlete.stem, "corrected"], body, b, constraints.muscle)
        options = RenderOptions(band=constraints.activation_band, muscle=constraints.muscle)
        render_scene(tracks, body, out / "overlay.mp4", out / "overlay.png", options, source, cam,
                     progress=_Progress("rendering"))
    click.echo(text, nl=False)
    click.echo(f"-> {out}/ (corrected.mot, coach.json, coach.txt"
               f"{'' if no_video else ', overlay.mp4, overlay.png'})")


if __name__ == "__main__":
    main()
