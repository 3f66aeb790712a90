"""A model bundle, opened for the CPU runtime: onnxruntime sessions plus numpy arrays.

The bundle is the contract between training and runtime (see bige.export.bundle). Opening one
checks its format version, the sha256 of every file, and the shapes the manifest promises, and
refuses a bundle that does not match with one clear line (BundleError), never a stack trace from
onnxruntime. Sessions are created once, with explicit options, on the CPU provider.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from .coordinates import COORDINATES, MUSCLES
from .errors import BigeError
from .kinematics import Pose, forward_kinematics
from .skeleton import Skeleton

FORMAT_VERSION = 1
_ONNX = ("encoder.onnx", "decoder.onnx", "decoder_codes.onnx", "surrogate.onnx", "fk.onnx",
         "pipeline.onnx")
_NPY = ("codebook.npy", "bank.npy", "bank_codes.npy", "fk_params.npy", "pipeline_fk_params.npy")


class BundleError(BigeError):
    pass


def default_bundle_path() -> Path:
    from importlib.resources import files

    return Path(str(files("bige.runtime").joinpath("default_bundle")))


def sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


@dataclass
class Bundle:
    path: Path
    manifest: dict
    threads: int = 1

    @staticmethod
    def open(path: str | Path | None = None, threads: int = 1, verify: bool = True) -> Bundle:
        path = default_bundle_path() if path is None else Path(path)
        manifest_file = path / "manifest.json"
        if not manifest_file.is_file():
            hint = " (the default bundle is not built yet: scripts/build_default_bundle.sh)" if (
                path == default_bundle_path()) else ""
            raise BundleError(f"{path}: not a bige bundle (no manifest.json){hint}")
        try:
            manifest = json.loads(manifest_file.read_text())
        except json.JSONDecodeError as err:
            raise BundleError(f"{manifest_file}: not valid JSON ({err.msg} at line {err.lineno})") from None
        version = manifest.get("format_version")
        if version != FORMAT_VERSION:
            raise BundleError(f"{path}: bundle format {version!r}, this bige reads {FORMAT_VERSION}")
        bundle = Bundle(path, manifest, threads)
        bundle._check(verify)
        return bundle

    # ------------------------------------------------------------ checks

    def _check(self, verify: bool) -> None:
        m = self.manifest
        files = m.get("files", {})
        for name in _ONNX + _NPY:
            if name not in files:
                raise BundleError(f"{self.path}: manifest lists no {name}")
            if not (self.path / name).is_file():
                raise BundleError(f"{self.path}: {name} is missing")
            if verify and sha256(self.path / name) != files[name]:
                raise BundleError(f"{self.path}: {name} does not match its sha256 in the manifest "
                                  "(modified or corrupted)")
        if m.get("coordinates") != list(COORDINATES):
            raise BundleError(f"{self.path}: the bundle's coordinates are not the model's 33 in order")
        if m.get("muscles") != list(MUSCLES):
            raise BundleError(f"{self.path}: the bundle's muscles are not the model's 80")
        shapes = {"codebook": (m["codes"], m["code_dim"]), "bank": (None, m["tokens"], m["code_dim"]),
                  "fk_params": (m["fk"]["n_params"],)}
        for name, shape in shapes.items():
            array = getattr(self, name)
            fits = array.ndim == len(shape) and all(
                s is None or s == a for s, a in zip(shape, array.shape, strict=True))
            if not fits:
                raise BundleError(f"{self.path}: {name}.npy has shape {array.shape}, "
                                  f"the manifest says {shape}")
        if m["frames"] != 4 * m["tokens"]:
            raise BundleError(f"{self.path}: frames ({m['frames']}) must be 4 x tokens ({m['tokens']})")
        for key in ("mean", "std"):
            if len(m["normalisation"][key]) != len(COORDINATES):
                raise BundleError(f"{self.path}: normalisation {key} must have 33 values")

    # ------------------------------------------------------------ arrays

    def _npy(self, name: str) -> np.ndarray:
        try:
            return np.load(self.path / name, allow_pickle=False)
        except ValueError as err:
            raise BundleError(f"{self.path}: {name} is not a plain numpy array ({err})") from None

    @cached_property
    def codebook(self) -> np.ndarray:
        return self._npy("codebook.npy").astype(np.float32)

    @cached_property
    def bank(self) -> np.ndarray:
        return self._npy("bank.npy").astype(np.float32)

    @cached_property
    def bank_codes(self) -> np.ndarray:
        return self._npy("bank_codes.npy")

    @cached_property
    def fk_params(self) -> np.ndarray:
        return self._npy("fk_params.npy").astype(np.float32)

    @cached_property
    def pipeline_fk_params(self) -> np.ndarray:
        return self._npy("pipeline_fk_params.npy").astype(np.float32)

    @cached_property
    def skeleton(self) -> Skeleton:
        return Skeleton.from_dict(self.manifest["skeleton"])

    @property
    def frames(self) -> int:
        return int(self.manifest["frames"])

    @property
    def tokens(self) -> int:
        return int(self.manifest["tokens"])

    @property
    def duration(self) -> float:
        return float(self.manifest["duration"]["median_s"])

    @cached_property
    def mean(self) -> np.ndarray:
        return np.array(self.manifest["normalisation"]["mean"], dtype=np.float32)

    @cached_property
    def std(self) -> np.ndarray:
        return np.array(self.manifest["normalisation"]["std"], dtype=np.float32)

    # ------------------------------------------------------------ sessions

    def session(self, name: str):  # type: ignore[no-untyped-def]
        """The onnxruntime session of encoder, decoder, decoder_codes, surrogate or fk."""
        cache = self.__dict__.setdefault("_sessions", {})
        if name not in cache:
            import onnxruntime as ort

            options = ort.SessionOptions()
            options.intra_op_num_threads = self.threads
            options.inter_op_num_threads = 1
            options.log_severity_level = 3
            try:
                cache[name] = ort.InferenceSession(str(self.path / f"{name}.onnx"), options,
                                                   providers=["CPUExecutionProvider"])
            except Exception as err:  # onnxruntime raises its own exception types
                raise BundleError(f"{self.path}: {name}.onnx cannot be loaded "
                                  f"({str(err).splitlines()[0][:200]})") from None
        return cache[name]

    def _run(self, name: str, feed: dict[str, np.ndarray]) -> list[np.ndarray]:
        try:
            return self.session(name).run(None, feed)
        except BundleError:
            raise
        except Exception as err:
            shapes = [v.shape for v in feed.values()]
            raise BundleError(f"{self.path}: {name}.onnx failed on inputs of shape {shapes} "
                              f"({str(err).splitlines()[0][:200]})") from None

    def evaluate(self, latents: np.ndarray, fk_params: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The search's one call per population: latents (B, L, D) -> x, q (B, T, 33), foot
        points (B, T, C, 3) and activations (B, T, 80). fk_params: a subject's foot chain
        (bige.runtime.fk_params.pack(skeleton.foot_chain())), the bundle's by default."""
        params = self.pipeline_fk_params if fk_params is None else fk_params.astype(np.float32)
        x, q, contacts, activations = self._run(
            "pipeline", {"latents": latents.astype(np.float32), "params": params})
        return {"x": x, "q": q, "contacts": contacts, "activations": activations}

    def normalise(self, q: np.ndarray) -> np.ndarray:
        return ((q - self.mean) / self.std).astype(np.float32)

    def denormalise(self, x: np.ndarray) -> np.ndarray:
        return (x * self.std + self.mean).astype(np.float32)

    def decode_codes(self, codes: np.ndarray) -> np.ndarray:
        """(B, L) code indices -> q (B, T, 33) radians/metres."""
        return self.denormalise(self._run("decoder_codes", {"codes": codes.astype(np.int64)})[0])

    def decode_latents(self, latents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(B, L, D) latents -> (x normalised, q) each (B, T, 33)."""
        x = self._run("decoder", {"latents": latents.astype(np.float32)})[0]
        return x, self.denormalise(x)

    def encode(self, q: np.ndarray) -> np.ndarray:
        """q (B, T, 33) -> continuous latents (B, L, D)."""
        return self._run("encoder", {"x": self.normalise(q)})[0]

    def activations(self, x: np.ndarray) -> np.ndarray:
        """Normalised kinematics (B, T, 33) -> surrogate activations (B, T, 80)."""
        return self._run("surrogate", {"x": x.astype(np.float32)})[0]

    def nearest_codes(self, latents: np.ndarray) -> np.ndarray:
        """(B, L, D) -> (B, L) index of the nearest codebook vector."""
        flat = latents.reshape(-1, latents.shape[-1])
        distance = (flat**2).sum(1)[:, None] - 2 * flat @ self.codebook.T + (self.codebook**2).sum(1)
        return distance.argmin(axis=1).reshape(latents.shape[:-1])

    def fk(self, q: np.ndarray, skeleton: Skeleton | None = None) -> Pose:
        """Forward kinematics in numpy (the source of truth; the bundle's skeleton by default)."""
        return forward_kinematics(skeleton or self.skeleton, q)
