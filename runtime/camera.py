"""A calibrated camera: OpenCap's `cameraIntrinsicsExtrinsics.pickle` or the same keys as JSON,
and the projection of OpenSim ground-frame points into its image.

OpenCap's keys (REFERENCE §5): intrinsicMat (3x3), distortion (1x5, OpenCV order), imageSize
([height, width] as OpenCap writes it, or [[h], [w]]), rotation (3x3) and translation (3x1, mm)
taking checkerboard-world points into the camera frame (OpenCV's solvePnP convention), and
rotation_EulerAngles (ignored). OpenCap's kinematics are not in the checkerboard frame: its
pipeline rotates the triangulated points into OpenSim's frame (Y up) by a fixed rotation that
depends on where the checkerboard stood (`placement`), so projecting an OpenSim point undoes that
rotation first:

    backWall      space-fixed y +90 deg, then z 180 deg    (OpenCap's default placement)
    backWall_upsideDown   space-fixed y -90 deg
    ground        space-fixed x +90 deg, then y +90 deg
    none          identity (the camera was calibrated in OpenSim's frame)

A pickle is code: `load_camera` reads it with an unpickler that admits only plain containers and
numpy arrays, and refuses anything else before it can run.
"""

from __future__ import annotations

import io
import json
import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import BigeError

PLACEMENTS: dict[str, tuple[str, tuple[float, ...]]] = {
    "backWall": ("yz", (90.0, 180.0)),
    "backWall_upsideDown": ("y", (-90.0,)),
    "ground": ("xy", (90.0, 90.0)),
    "none": ("", ()),
}

# What a camera pickle may contain besides dicts, lists, tuples, strings and numbers (which the
# pickle protocol builds without looking anything up): numpy arrays, their dtypes and scalars.
_ALLOWED = {
    ("numpy.core.multiarray", "_reconstruct"), ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"), ("numpy._core.multiarray", "scalar"),
    ("numpy.core.numeric", "_frombuffer"), ("numpy._core.numeric", "_frombuffer"),
    ("numpy", "ndarray"), ("numpy", "dtype"), ("collections", "OrderedDict"),
}


class CameraError(BigeError):
    pass


class _SafeUnpickler(pickle.Unpickler):
    def __init__(self, data: bytes, source: Path) -> None:
        super().__init__(io.BytesIO(data))
        self.source = source

    def find_class(self, module: str, name: str) -> object:
        if (module, name) in _ALLOWED:
            return super().find_class(module, name)
        raise CameraError(f"{self.source}: refused to load {module}.{name} (a pickle can run code; "
                          "a camera file may hold only plain containers and numpy arrays)")


def _rotation(axes: str, degrees: tuple[float, ...]) -> np.ndarray:
    """Space-fixed (extrinsic) rotations applied in order: R = R_last ... R_first."""
    out = np.eye(3)
    for axis, angle in zip(axes, degrees, strict=True):
        c, s = np.cos(np.radians(angle)), np.sin(np.radians(angle))
        r = {"x": [[1, 0, 0], [0, c, -s], [0, s, c]],
             "y": [[c, 0, s], [0, 1, 0], [-s, 0, c]],
             "z": [[c, -s, 0], [s, c, 0], [0, 0, 1]]}[axis]
        out = np.array(r) @ out
    return out


@dataclass(frozen=True)
class Camera:
    intrinsics: np.ndarray          # (3, 3)
    distortion: np.ndarray          # (5,)
    size: tuple[int, int]           # (width, height) pixels
    rotation: np.ndarray            # (3, 3) world -> camera
    translation_mm: np.ndarray      # (3,)
    world_to_opensim: np.ndarray    # (3, 3) the placement rotation

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """OpenSim ground-frame points (..., 3) in metres -> pixels (..., 2)."""
        import cv2

        flat = np.asarray(points_m, dtype=np.float64).reshape(-1, 3) * 1000.0
        world = flat @ self.world_to_opensim          # = (R_placement^T p) for each row p
        rvec, _ = cv2.Rodrigues(self.rotation)
        pixels, _ = cv2.projectPoints(world, rvec, self.translation_mm.reshape(3, 1),
                                      self.intrinsics, self.distortion)
        return pixels.reshape(np.shape(points_m)[:-1] + (2,))

    def in_front(self, points_m: np.ndarray) -> np.ndarray:
        """(...,) whether each point lies in front of the camera."""
        world = np.asarray(points_m, dtype=np.float64).reshape(-1, 3) * 1000.0 @ self.world_to_opensim
        depth = (world @ self.rotation.T + self.translation_mm)[:, 2]
        return (depth > 0).reshape(np.shape(points_m)[:-1])

    def to_dict(self) -> dict:
        return {"intrinsicMat": self.intrinsics.tolist(), "distortion": self.distortion.tolist(),
                "imageSize": [self.size[1], self.size[0]], "rotation": self.rotation.tolist(),
                "translation": self.translation_mm.tolist()}


def _matrix(data: dict, key: str, shape: tuple[int, ...], source: Path) -> np.ndarray:
    if key not in data:
        raise CameraError(f"{source}: no {key!r} (camera files need intrinsicMat, distortion, "
                          "imageSize, rotation, translation)")
    try:
        value = np.asarray(data[key], dtype=np.float64)
    except (TypeError, ValueError):
        raise CameraError(f"{source}: {key} is not numeric") from None
    if value.size != int(np.prod(shape)) or not np.all(np.isfinite(value)):
        raise CameraError(f"{source}: {key} must be {'x'.join(map(str, shape))} finite numbers, "
                          f"got shape {value.shape}")
    return value.reshape(shape)


def camera_from_dict(data: object, source: Path, placement: str = "backWall") -> Camera:
    if not isinstance(data, dict):
        raise CameraError(f"{source}: expected a mapping of camera parameters, got {type(data).__name__}")
    if placement not in PLACEMENTS:
        raise CameraError(f"unknown checkerboard placement {placement!r}; known: {', '.join(PLACEMENTS)}")
    size = _matrix(data, "imageSize", (2,), source).astype(int)
    distortion = np.zeros(5)
    raw = np.asarray(data.get("distortion", np.zeros(5)), dtype=np.float64).ravel()
    distortion[: min(5, raw.size)] = raw[:5]
    rotation = _matrix(data, "rotation", (3, 3), source)
    orthonormal = np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-3)
    if not orthonormal or abs(np.linalg.det(rotation) - 1.0) > 1e-3:
        raise CameraError(f"{source}: rotation is not a rotation matrix")
    if "world_to_opensim" in data:
        world = _matrix(data, "world_to_opensim", (3, 3), source)
    else:
        world = _rotation(*PLACEMENTS[placement])
    return Camera(_matrix(data, "intrinsicMat", (3, 3), source), distortion,
                  (int(size[1]), int(size[0])), rotation,
                  _matrix(data, "translation", (3,), source), world)


def load_camera(path: str | Path, placement: str = "backWall") -> Camera:
    """A camera from OpenCap's pickle (restricted unpickler) or an equivalent JSON file."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise CameraError(f"{path}: no such camera file") from None
    if path.suffix.lower() == ".json":
        try:
            content = json.loads(data)
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise CameraError(f"{path}: not valid JSON ({err})") from None
    else:
        try:
            content = _SafeUnpickler(data, path).load()
        except CameraError:
            raise
        except Exception as err:  # a broken pickle raises many different types
            raise CameraError(f"{path}: not a readable camera pickle ({type(err).__name__}: {err})") from None
    return camera_from_dict(content, path, placement)
