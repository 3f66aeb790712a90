"""A skeleton's numbers packed into one flat vector, and the layout that reads them back.

The PyTorch FK layer (and the fk.onnx exported from it) takes the coordinates *and* this vector
as inputs, so one exported graph serves every scaled model of the same structure (the Lai-Arnold
family): the runtime packs a subject's skeleton here, in numpy, and feeds it to the graph.

What is a number (in the vector): offset rotations and translations, every function's
coefficients (times its MultiplierFunction scale; splines as knots plus their cubic
coefficients), body masses and mass centres, foot point locations. What is structure (in the
layout, fixed when the graph is built): which body is whose parent, the joint axes, the kind of
every function, which coordinate drives it.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass

import numpy as np

from .coordinates import COORDINATES
from .errors import BigeError
from .kinematics import euler_xyz
from .skeleton import Function, Skeleton, simm_spline_coefficients


@dataclass(frozen=True)
class FunctionSlot:
    kind: str            # constant, linear, polynomial, spline
    start: int           # first number in the vector
    size: int            # how many numbers (spline: 5 x knots: x, y, b, c, d)
    source: int          # index into the coordinate values (33 given + coupled ones); -1: none


@dataclass(frozen=True)
class AxisSlot:
    axis: tuple[float, float, float]    # unit vector
    function: FunctionSlot


@dataclass(frozen=True)
class JointSlot:
    parent: int          # body index, -1 for ground
    parent_rotation: int  # start of 9 numbers (row-major 3x3)
    parent_translation: int
    child_rotation: int
    child_translation: int
    rotations: tuple[AxisSlot, ...]
    translations: tuple[AxisSlot, ...]


@dataclass(frozen=True)
class Layout:
    coordinates: tuple[str, ...]          # the given coordinates, in order
    coupled: tuple[tuple[str, FunctionSlot], ...]  # dependent name, function of its source
    joints: tuple[JointSlot, ...]         # joints[i] places body i
    masses: int                           # start of one mass per body
    mass_centers: int                     # start of 3 per body
    contact_bodies: tuple[int, ...]
    contact_locations: int                # start of 3 per contact point
    size: int

    def signature(self) -> str:
        """A hash of the structure: two skeletons with the same signature fit the same graph."""
        return hashlib.sha256(json.dumps(asdict(self), sort_keys=True).encode()).hexdigest()[:16]


class _Packer:
    def __init__(self) -> None:
        self.values: list[float] = []

    def add(self, numbers) -> int:  # type: ignore[no-untyped-def]
        start = len(self.values)
        self.values.extend(float(v) for v in np.ravel(numbers))
        return start

    def function(self, function: Function, source: int) -> FunctionSlot:
        s = function.scale
        if function.kind == "constant":
            numbers = [s * function.coefficients[0]]
        elif function.kind in ("linear", "polynomial"):
            numbers = [s * c for c in function.coefficients]
        elif function.kind == "spline":
            x, y = np.array(function.x), np.array(function.y)
            b, c, d = simm_spline_coefficients(x, y)
            numbers = np.concatenate([x, s * y, s * b, s * c, s * d]).tolist()
        else:
            raise BigeError(f"unknown function kind {function.kind!r}")
        return FunctionSlot(function.kind, self.add(numbers), len(numbers), source)


def pack(skeleton: Skeleton, coordinates: tuple[str, ...] = COORDINATES) -> tuple[Layout, np.ndarray]:
    """The layout and the float64 vector of a skeleton's numbers."""
    packer = _Packer()
    sources = {name: i for i, name in enumerate(coordinates)}
    coupled = []
    for coupler in skeleton.couplers:
        if coupler.independent not in sources:
            raise BigeError(f"coupler {coupler.dependent} needs {coupler.independent}, not given")
        coupled.append((coupler.dependent, packer.function(coupler.function, sources[coupler.independent])))
        sources[coupler.dependent] = len(sources)

    body_index = {b.name: i for i, b in enumerate(skeleton.bodies)}
    joints = []
    for joint in skeleton.joints:
        def axes(group, joint=joint):  # type: ignore[no-untyped-def]
            slots = []
            for a in group:
                if a.coordinate is not None and a.coordinate not in sources:
                    raise BigeError(f"joint {joint.name} needs coordinate {a.coordinate}, not given")
                direction = np.array(a.axis, dtype=np.float64)
                direction /= np.linalg.norm(direction)
                source = -1 if a.coordinate is None else sources[a.coordinate]
                slots.append(AxisSlot(tuple(direction.tolist()), packer.function(a.function, source)))
            return tuple(slots)

        joints.append(JointSlot(
            parent=-1 if joint.parent == "ground" else body_index[joint.parent],
            parent_rotation=packer.add(euler_xyz(joint.parent_offset.orientation)),
            parent_translation=packer.add(joint.parent_offset.translation),
            child_rotation=packer.add(euler_xyz(joint.child_offset.orientation)),
            child_translation=packer.add(joint.child_offset.translation),
            rotations=axes(joint.rotations),
            translations=axes(joint.translations),
        ))
    masses = packer.add([b.mass for b in skeleton.bodies])
    centers = packer.add([b.mass_center for b in skeleton.bodies])
    contacts = len(packer.values)
    if skeleton.contacts:
        contacts = packer.add([c.location for c in skeleton.contacts])
    layout = Layout(
        coordinates=tuple(coordinates),
        coupled=tuple(coupled),
        joints=tuple(joints),
        masses=masses,
        mass_centers=centers,
        contact_bodies=tuple(body_index[c.body] for c in skeleton.contacts),
        contact_locations=contacts,
        size=len(packer.values),
    )
    return layout, np.array(packer.values)
