"""Clinician-defined constraints: term weights and bands, from a TOML file or a shipped preset.

    name = "vasmed 0.25-0.35"
    description = "..."
    [weights]            # defaults: the supplementary's Table 3
    tilt = 0.5
    asymmetry = 1.0
    angular_velocity = 0.5
    com_velocity = 50.0
    com_acceleration = 100.0
    sliding = 0.1
    muscle_activation = 1.0
    proximity = 0.01
    depth = 0.0
    [activation]         # the muscle activation constraint (L_MAC)
    muscle = "vasmed"
    band = [0.25, 0.35]
    [tilt]               # pelvis tilt at peak activation, degrees
    band_deg = [-35.0, -15.0]
    [depth]              # optional: deepest knee flexion at least this, degrees
    min_deg = 100.0
    [asymmetry]          # optional: RMS left-right flexion difference at most this, degrees
    max_deg = 3.0
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, replace
from importlib.resources import files
from pathlib import Path

from .coordinates import MUSCLES
from .errors import BigeError

TABLE3_WEIGHTS: dict[str, float] = {
    "tilt": 0.5, "asymmetry": 1.0, "angular_velocity": 0.5, "com_velocity": 50.0,
    "com_acceleration": 100.0, "sliding": 0.1, "muscle_activation": 1.0, "proximity": 0.01,
    "depth": 0.0,
}
_SECTIONS = {"name", "description", "weights", "activation", "tilt", "depth", "asymmetry"}


@dataclass(frozen=True)
class Constraints:
    name: str = "default"
    description: str = ""
    weights: dict[str, float] = field(default_factory=lambda: dict(TABLE3_WEIGHTS))
    muscle: str = "vasmed"
    activation_band: tuple[float, float] = (0.25, 0.35)
    tilt_band_deg: tuple[float, float] = (-35.0, -15.0)
    depth_min_deg: float | None = None
    asymmetry_max_deg: float | None = None

    def with_weights(self, **weights: float) -> Constraints:
        return replace(self, weights=self.weights | weights)


def _band(value: object, where: str, low: float, high: float) -> tuple[float, float]:
    if (not isinstance(value, list) or len(value) != 2
            or not all(isinstance(v, int | float) for v in value)):
        raise BigeError(f"{where}: expected [low, high], got {value!r}")
    a, b = float(value[0]), float(value[1])
    if not (low <= a < b <= high):
        raise BigeError(f"{where}: need {low} <= low < high <= {high}, got [{a}, {b}]")
    return a, b


def _number(value: object, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise BigeError(f"{where}: expected a number, got {value!r}")
    return float(value)


def parse_constraints(data: dict, source: str) -> Constraints:
    unknown = set(data) - _SECTIONS
    if unknown:
        raise BigeError(f"{source}: unknown section(s) {', '.join(sorted(unknown))} "
                        f"(known: {', '.join(sorted(_SECTIONS))})")
    weights = dict(TABLE3_WEIGHTS)
    for key, value in data.get("weights", {}).items():
        if key not in TABLE3_WEIGHTS:
            raise BigeError(f"{source}: [weights] {key}: unknown term "
                            f"(known: {', '.join(TABLE3_WEIGHTS)})")
        weights[key] = _number(value, f"{source}: [weights] {key}")
        if weights[key] < 0:
            raise BigeError(f"{source}: [weights] {key}: weights cannot be negative")
    activation = data.get("activation", {})
    muscle = activation.get("muscle", "vasmed")
    if f"{muscle}_r" not in MUSCLES:
        raise BigeError(f"{source}: [activation] muscle {muscle!r} is not one of the model's muscles")
    band = _band(activation.get("band", [0.25, 0.35]), f"{source}: [activation] band", 0.0, 1.0)
    tilt = _band(data.get("tilt", {}).get("band_deg", [-35.0, -15.0]), f"{source}: [tilt] band_deg",
                 -90.0, 90.0)
    depth = data.get("depth", {}).get("min_deg")
    asym = data.get("asymmetry", {}).get("max_deg")
    return Constraints(
        name=str(data.get("name", Path(source).stem)), description=str(data.get("description", "")),
        weights=weights, muscle=muscle, activation_band=band, tilt_band_deg=tilt,
        depth_min_deg=None if depth is None else _number(depth, f"{source}: [depth] min_deg"),
        asymmetry_max_deg=None if asym is None else _number(asym, f"{source}: [asymmetry] max_deg"),
    )


def load_constraints(path: str | Path) -> Constraints:
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise BigeError(f"{path}: no such constraints file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise BigeError(f"{path}: not valid TOML ({err})") from None
    return parse_constraints(data, str(path))


def presets() -> dict[str, Constraints]:
    """The presets shipped with the package, by name (the file stem)."""
    folder = files("bige.runtime").joinpath("presets")
    found = {}
    for entry in sorted(folder.iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".toml"):
            stem = entry.name[: -len(".toml")]
            found[stem] = parse_constraints(tomllib.loads(entry.read_text()), f"preset {stem}")
    return found


def load_preset(name: str) -> Constraints:
    available = presets()
    if name not in available:
        raise BigeError(f"unknown preset {name!r}; available: {', '.join(available)}")
    return available[name]
