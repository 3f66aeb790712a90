"""Export trained models to a bundle: a folder the CPU runtime reads without torch.

    encoder.onnx          x (B, T, 33) normalised      -> latents (B, L, D)
    decoder.onnx          latents (B, L, D)            -> x (B, T, 33)   (continuous latents)
    decoder_codes.onnx    codes (B, L) int64           -> x (B, T, 33)   (code indices, a Gather)
    surrogate.onnx        x (B, T, 33)                 -> activations (B, T, 80)
    fk.onnx               q (B, T, 33), params (P,)    -> bodies, joint centres, foot points, COM
    pipeline.onnx         latents (B, L, D), params    -> x, q, foot points, activations: what the
                          search evaluates, in one run call (FK of the foot chain only)
    codebook.npy (K, D), bank.npy (N, L, D) training latents for the proximity term,
    bank_codes.npy (N, L) their code indices, fk_params.npy (P,) the default skeleton's numbers,
    manifest.json         everything else, with the sha256 of every file.

ONNX export notes (REFERENCE §5): dynamo=False with dynamic_axes (the dynamo exporter ignores
them); example inputs with batch >= 2 so the batch axis is not frozen; the transformer's fast
path is disabled during export; nearest-code search stays in numpy (cdist does not export).
"""

from __future__ import annotations

import json
import platform
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import torch

from bige.export.fk import OPSET, export_fk
from bige.runtime.bundle import sha256
from bige.runtime.coordinates import COORDINATES, MUSCLES
from bige.runtime.errors import BigeError
from bige.runtime.fk_params import Layout, pack
from bige.runtime.skeleton import Skeleton, default_skeleton
from bige.training.dataset import load_dataset
from bige.training.fk import ForwardKinematics
from bige.training.surrogate import Surrogate
from bige.training.train_surrogate import load_surrogate
from bige.training.train_vqvae import Normalisation, load_vqvae
from bige.training.vqvae import VQVAE

FORMAT_VERSION = 1


class _Decoder(torch.nn.Module):
    def __init__(self, vqvae) -> None:  # type: ignore[no-untyped-def]
        super().__init__()
        self.vqvae = vqvae

    def forward(self, latents: torch.Tensor) -> torch.Tensor:
        return self.vqvae.decode_latents(latents)


class _DecoderCodes(_Decoder):
    def forward(self, codes: torch.Tensor) -> torch.Tensor:  # type: ignore[override]
        return self.vqvae.decode_indices(codes)


class _Pipeline(torch.nn.Module):
    """What the search evaluates per candidate, in one graph: latents -> decoder -> kinematics
    -> foot-chain FK and surrogate."""

    def __init__(self, vqvae, surrogate, fk, mean: np.ndarray, std: np.ndarray) -> None:  # type: ignore[no-untyped-def]
        super().__init__()
        self.vqvae, self.surrogate, self.fk = vqvae, surrogate, fk
        self.register_buffer("mean", torch.tensor(mean, dtype=torch.float32))
        self.register_buffer("std", torch.tensor(std, dtype=torch.float32))

    def forward(self, latents: torch.Tensor, params: torch.Tensor):  # type: ignore[no-untyped-def]
        x = self.vqvae.decode_latents(latents)
        q = x * self.std + self.mean
        contacts = self.fk(q, params)[3]
        return x, q, contacts, self.surrogate(x)


class _Encoder(_Decoder):
    def forward(self, x: torch.Tensor) -> torch.Tensor:  # type: ignore[override]
        return self.vqvae.encode(x)


def _export(module: torch.nn.Module, example: torch.Tensor, path: Path, inp: str, out: str,
            axes_in: dict[int, str], axes_out: dict[int, str]) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    torch.onnx.export(module.eval(), (example,), str(tmp), dynamo=False, opset_version=OPSET,
                      input_names=[inp], output_names=[out],
                      dynamic_axes={inp: axes_in, out: axes_out})
    tmp.replace(path)


@contextmanager
def _without_mha_fastpath() -> Iterator[None]:
    """Trace attention through its plain ops, not the fused fast path (see the notes above)."""
    previous = torch.backends.mha.get_fastpath_enabled()
    torch.backends.mha.set_fastpath_enabled(False)
    try:
        yield
    finally:
        torch.backends.mha.set_fastpath_enabled(previous)


def export_pipeline(vqvae: VQVAE, surrogate: Surrogate, norm: Normalisation, skeleton: Skeleton,
                    tokens: int, path: Path) -> tuple[Layout, np.ndarray]:
    """The search's one graph (latents -> decoder -> foot-chain FK and surrogate) for motions of
    `tokens` tokens. The batch axis is dynamic; the length is fixed by the trace (the legacy
    exporter bakes the attention's reshape sizes), so a bundle holds it for its own frame count.
    Returns the foot chain's layout and default parameters."""
    feet_layout, feet_params = pack(skeleton.foot_chain())
    pipeline = _Pipeline(vqvae, surrogate, ForwardKinematics(feet_layout, feet_params), norm.mean, norm.std)
    batch_frames = {0: "batch", 1: "frames"}
    tmp = path.with_name(f".{path.name}.tmp")
    with _without_mha_fastpath():
        torch.onnx.export(
            pipeline.eval(),
            (torch.zeros(2, tokens, vqvae.config.code_dim), torch.tensor(feet_params, dtype=torch.float32)),
            str(tmp), dynamo=False, opset_version=OPSET, input_names=["latents", "params"],
            output_names=["x", "q", "contacts", "activations"],
            dynamic_axes={"latents": {0: "batch", 1: "tokens"}, "x": batch_frames, "q": batch_frames,
                          "contacts": batch_frames, "activations": batch_frames})
    tmp.replace(path)
    return feet_layout, feet_params


def export_bundle(checkpoints: Path, dataset_dir: Path, out: Path,
                  skeleton: Skeleton | None = None) -> dict:
    """Write a bundle from OUT-of-training checkpoints (vqvae.pt, surrogate.pt) and the dataset
    they were trained on."""
    vqvae_path, surrogate_path = checkpoints / "vqvae.pt", checkpoints / "surrogate.pt"
    for path in (vqvae_path, surrogate_path):
        if not path.is_file():
            raise BigeError(f"{path}: missing (train the VQ-VAE and the surrogate first)")
    vqvae, norm, vq_ckpt = load_vqvae(vqvae_path)
    surrogate, sur_ckpt = load_surrogate(surrogate_path)
    data = load_dataset(dataset_dir)
    skeleton = skeleton or default_skeleton()
    frames = int(data.arrays["q"].shape[1])
    tokens = frames // 4
    out.mkdir(parents=True, exist_ok=True)

    train = data.select("train")
    with torch.no_grad():
        bank = vqvae.encode(torch.tensor(norm.apply(data.arrays["q"][train]))).numpy()
        bank_codes = vqvae.quantise(torch.tensor(bank)).numpy()
    np.save(out / "codebook.npy", vqvae.codebook.embedding.numpy().astype(np.float32))
    np.save(out / "bank.npy", bank.astype(np.float32))
    np.save(out / "bank_codes.npy", bank_codes.astype(np.int64))

    d, k = vqvae.config.code_dim, vqvae.config.codes
    batch_frames = {0: "batch", 1: "frames"}
    batch_tokens = {0: "batch", 1: "tokens"}
    _export(_Encoder(vqvae), torch.zeros(2, frames, 33), out / "encoder.onnx", "x", "latents",
            batch_frames, batch_tokens)
    _export(_Decoder(vqvae), torch.zeros(2, tokens, d), out / "decoder.onnx", "latents", "x",
            batch_tokens, batch_frames)
    _export(_DecoderCodes(vqvae), torch.zeros(2, tokens, dtype=torch.long), out / "decoder_codes.onnx",
            "codes", "x", batch_tokens, batch_frames)
    with _without_mha_fastpath():
        _export(surrogate, torch.zeros(2, frames, 33), out / "surrogate.onnx", "x", "activations",
                batch_frames, batch_frames)
    fk_info = export_fk(skeleton, out / "fk.onnx")
    np.save(out / "fk_params.npy", fk_info.pop("default_params"))

    feet_layout, feet_params = export_pipeline(vqvae, surrogate, norm, skeleton, tokens,
                                               out / "pipeline.onnx")
    np.save(out / "pipeline_fk_params.npy", feet_params.astype(np.float32))
    fk_info["pipeline_signature"] = feet_layout.signature()

    durations = data.arrays["duration"][train]
    import onnx
    import onnxruntime

    files = sorted(p.name for p in out.iterdir() if p.suffix in (".onnx", ".npy"))
    manifest = {
        "format_version": FORMAT_VERSION,
        "coordinates": list(COORDINATES),
        "muscles": list(MUSCLES),
        "units": "q: rotations in radians, translations in metres; models work on x = (q - mean) / std",
        "frames": frames,
        "tokens": tokens,
        "code_dim": d,
        "codes": k,
        "duration": {"convention": "a sample spans the median training rep duration unless told "
                                   "otherwise; frames are evenly spaced over it",
                     "median_s": float(np.median(durations)), "min_s": float(durations.min()),
                     "max_s": float(durations.max())},
        "normalisation": {"mean": norm.mean.tolist(), "std": norm.std.tolist()},
        "proximity": {"bank": "bank.npy", "codes": "bank_codes.npy", "reps": int(len(train)),
                      "what": "continuous encoder latents of the training reps (mirrors included)"},
        "skeleton": json.loads(skeleton.to_json()),
        "fk": fk_info | {"params": "fk_params.npy"},
        "models": {"vqvae": vq_ckpt["model_config"], "surrogate": sur_ckpt["model_config"],
                   "vqvae_step": int(vq_ckpt["step"]), "surrogate_report": sur_ckpt.get("report")},
        "training_data": {"n_reps": data.manifest["n_reps"], "counts": data.manifest["counts"],
                          "holdout": data.manifest["config"]["holdout"],
                          "activation_source": data.manifest.get("activation_source"),
                          "content_sha256": data.manifest["content_sha256"]},
        "versions": {"bige": bige_version(), "torch": torch.__version__, "onnx": onnx.__version__,
                     "onnxruntime": onnxruntime.__version__, "python": platform.python_version(),
                     "opset": OPSET},
        "files": {name: sha256(out / name) for name in files},
    }
    tmp = out / ".manifest.json.tmp"
    tmp.write_text(json.dumps(manifest, indent=1) + "\n")
    tmp.replace(out / "manifest.json")
    return manifest


def bige_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("bige")
    except PackageNotFoundError:
        return "unknown"


__all__ = ["export_bundle", "FORMAT_VERSION"]
