"""The skeleton of an OpenSim model as plain data: bodies, joints, spatial transforms, couplers.

Parsed from a `.osim` file with the standard library's XML parser (no OpenSim needed), and
serialisable to JSON so it can travel in a model bundle and personalise forward kinematics to a
subject's scaled model.

Conventions (OpenSim's):
- An offset frame's orientation is a body-fixed X-Y-Z rotation sequence: R = Rx(a) Ry(b) Rz(c).
- A CustomJoint's SpatialTransform gives the child frame M in the parent frame F: three rotations
  about successive body-fixed axes, R_FM = R(axis1, f1) R(axis2, f2) R(axis3, f3), and a
  translation sum_i f_i * axis_i expressed in F. Each f is a function of one coordinate (or none).
- A PinJoint rotates about the joint frames' common z axis; a WeldJoint does not move.
- Every joint is stored here in the CustomJoint form (3 rotation + 3 translation axes), so
  forward kinematics treats all joints alike.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .errors import BigeError


@dataclass(frozen=True)
class Function:
    """A scalar function of one coordinate, as OpenSim defines it.

    kind: "constant" (coefficients = (value,)), "linear" ((slope, intercept)), "polynomial"
    (coefficients from highest to lowest order), "spline" (OpenSim's SimmSpline through x, y).
    scale multiplies the result (OpenSim's MultiplierFunction, which scaling writes around a
    function)."""

    kind: str
    coefficients: tuple[float, ...] = ()
    x: tuple[float, ...] = ()
    y: tuple[float, ...] = ()
    scale: float = 1.0

    def __call__(self, value: np.ndarray) -> np.ndarray:
        value = np.asarray(value, dtype=np.float64)
        if self.kind == "constant":
            out = np.full_like(value, self.coefficients[0])
        elif self.kind == "linear":
            out = self.coefficients[0] * value + self.coefficients[1]
        elif self.kind == "polynomial":
            out = np.polyval(np.array(self.coefficients), value)
        elif self.kind == "spline":
            out = simm_spline(np.array(self.x), np.array(self.y), value)
        else:
            raise BigeError(f"unknown function kind {self.kind!r}")
        return self.scale * out


@dataclass(frozen=True)
class Axis:
    """One TransformAxis: `function(coordinate)` radians about, or metres along, `axis`."""

    axis: tuple[float, float, float]
    function: Function
    coordinate: str | None = None      # None: the function is a constant


@dataclass(frozen=True)
class Offset:
    """A fixed frame on a body: translation (m) and X-Y-Z body-fixed orientation (rad)."""

    translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Joint:
    name: str
    kind: str                          # "custom", "pin" or "weld" in the source model
    parent: str                        # body name, or "ground"
    child: str
    parent_offset: Offset
    child_offset: Offset
    rotations: tuple[Axis, Axis, Axis]
    translations: tuple[Axis, Axis, Axis]


@dataclass(frozen=True)
class Body:
    name: str
    mass: float
    mass_center: tuple[float, float, float]
    inertia: tuple[float, ...]         # Ixx Iyy Izz Ixy Ixz Iyz about the mass centre
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)  # the meshes' scale factors


@dataclass(frozen=True)
class Coupler:
    """A dependent coordinate that follows an independent one (the patella's `_beta`)."""

    dependent: str
    independent: str
    function: Function


@dataclass(frozen=True)
class ContactPoint:
    """A foot point: a contact sphere's centre (m) in a body's frame."""

    name: str
    body: str
    location: tuple[float, float, float]
    radius: float = 0.0


@dataclass(frozen=True)
class Skeleton:
    name: str
    bodies: tuple[Body, ...]           # in joint order: every parent before its children
    joints: tuple[Joint, ...]          # joints[i] moves bodies[i]
    couplers: tuple[Coupler, ...]
    coordinates: tuple[str, ...]       # every coordinate of the model, in the model's order
    contacts: tuple[ContactPoint, ...] = field(default=())

    @property
    def body_names(self) -> tuple[str, ...]:
        return tuple(b.name for b in self.bodies)

    @property
    def total_mass(self) -> float:
        return float(sum(b.mass for b in self.bodies))

    def to_json(self) -> str:
        return json.dumps(asdict(self))

    @staticmethod
    def from_dict(data: dict) -> Skeleton:
        def function(d: dict) -> Function:
            return Function(d["kind"], tuple(d["coefficients"]), tuple(d["x"]), tuple(d["y"]),
                            d["scale"])

        def axis(d: dict) -> Axis:
            return Axis(tuple(d["axis"]), function(d["function"]), d["coordinate"])

        def offset(d: dict) -> Offset:
            return Offset(tuple(d["translation"]), tuple(d["orientation"]))

        return Skeleton(
            name=data["name"],
            bodies=tuple(Body(b["name"], b["mass"], tuple(b["mass_center"]), tuple(b["inertia"]),
                              tuple(b["scale"])) for b in data["bodies"]),
            joints=tuple(Joint(j["name"], j["kind"], j["parent"], j["child"],
                               offset(j["parent_offset"]), offset(j["child_offset"]),
                               tuple(axis(a) for a in j["rotations"]),  # type: ignore[arg-type]
                               tuple(axis(a) for a in j["translations"]))  # type: ignore[arg-type]
                         for j in data["joints"]),
            couplers=tuple(Coupler(c["dependent"], c["independent"], function(c["function"]))
                           for c in data["couplers"]),
            coordinates=tuple(data["coordinates"]),
            contacts=tuple(ContactPoint(c["name"], c["body"], tuple(c["location"]), c["radius"])
                           for c in data["contacts"]),
        )

    @staticmethod
    def from_json(text: str) -> Skeleton:
        return Skeleton.from_dict(json.loads(text))

    def chain_to(self, bodies: set[str]) -> Skeleton:
        """Only the joints that place `bodies` (and their ancestors), and the contact points on
        them. Forward kinematics of the foot chain (pelvis to toes, 11 of the 22 bodies) is all
        the search's sliding term needs; its centre of mass is that of the chain only."""
        parent = {j.child: j.parent for j in self.joints}
        keep: set[str] = set()
        for body in bodies:
            while body != "ground" and body not in keep:
                keep.add(body)
                body = parent[body]
        joints = tuple(j for j in self.joints if j.child in keep)
        return Skeleton(self.name, tuple(b for b in self.bodies if b.name in keep), joints,
                        self.couplers, self.coordinates,
                        tuple(c for c in self.contacts if c.body in keep))

    def foot_chain(self) -> Skeleton:
        return self.chain_to({c.body for c in self.contacts})

    def with_contacts(self, contacts: tuple[ContactPoint, ...]) -> Skeleton:
        return Skeleton(self.name, self.bodies, self.joints, self.couplers, self.coordinates,
                        contacts)


# ---------------------------------------------------------------- OpenSim's SimmSpline


def simm_spline_coefficients(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, ...]:
    """Cubic spline coefficients (b, c, d) as OpenSim's SimmSpline computes them: the
    Forsythe-Malcolm-Moler spline, whose end conditions match the third derivative of the cubic
    through the first (and last) four points. y(t) = y_k + dt (b_k + dt (c_k + dt d_k))."""
    n = x.size
    if n < 2:
        raise BigeError("a SimmSpline needs at least 2 points")
    if n == 2:
        slope = (y[1] - y[0]) / (x[1] - x[0])
        return np.full(2, slope), np.zeros(2), np.zeros(2)
    b, c, d = np.zeros(n), np.zeros(n), np.zeros(n)
    last = n - 1
    d[0] = x[1] - x[0]
    c[1] = (y[1] - y[0]) / d[0]
    for i in range(1, last):
        d[i] = x[i + 1] - x[i]
        b[i] = 2.0 * (d[i - 1] + d[i])
        c[i + 1] = (y[i + 1] - y[i]) / d[i]
        c[i] = c[i + 1] - c[i]
    b[0] = -d[0]
    b[last] = -d[n - 2]
    c[0] = c[last] = 0.0
    if n > 3:
        c[0] = c[2] / (x[3] - x[1]) - c[1] / (x[2] - x[0])
        c[last] = c[n - 2] / (x[last] - x[n - 3]) - c[n - 3] / (x[n - 2] - x[n - 4])
        c[0] = c[0] * d[0] * d[0] / (x[3] - x[0])
        c[last] = -c[last] * d[n - 2] * d[n - 2] / (x[last] - x[n - 4])
    for i in range(1, n):  # forward elimination
        t = d[i - 1] / b[i - 1]
        b[i] -= t * d[i - 1]
        c[i] -= t * c[i - 1]
    c[last] /= b[last]  # back substitution
    for i in range(n - 2, -1, -1):
        c[i] = (c[i] - d[i] * c[i + 1]) / b[i]
    b[last] = (y[last] - y[n - 2]) / d[n - 2] + d[n - 2] * (c[n - 2] + 2.0 * c[last])
    for i in range(last):
        b[i] = (y[i + 1] - y[i]) / d[i] - d[i] * (c[i + 1] + 2.0 * c[i])
        d[i] = (c[i + 1] - c[i]) / d[i]
        c[i] *= 3.0
    c[last] *= 3.0
    d[last] = d[n - 2]
    return b, c, d


def simm_spline(x: np.ndarray, y: np.ndarray, value: np.ndarray) -> np.ndarray:
    """Evaluate a SimmSpline; outside [x0, xn] it extrapolates linearly with the end slope, as
    OpenSim does."""
    b, c, d = simm_spline_coefficients(x, y)
    k = np.clip(np.searchsorted(x, value, side="right") - 1, 0, x.size - 1)
    dt = value - x[k]
    inside = y[k] + dt * (b[k] + dt * (c[k] + dt * d[k]))
    below = y[0] + (value - x[0]) * b[0]
    above = y[-1] + (value - x[-1]) * b[-1]
    return np.where(value < x[0], below, np.where(value > x[-1], above, inside))


# ---------------------------------------------------------------- parsing .osim


def _floats(text: str | None, path: Path, what: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in (text or "").split())
    except ValueError:
        raise BigeError(f"{path}: {what} is not a list of numbers: {text!r}") from None


def _function(element: ET.Element, path: Path, where: str) -> Function:
    tag = element.tag
    if tag == "Constant":
        return Function("constant", _floats(element.findtext("value"), path, where))
    if tag == "LinearFunction":
        return Function("linear", _floats(element.findtext("coefficients"), path, where))
    if tag == "PolynomialFunction":
        return Function("polynomial", _floats(element.findtext("coefficients"), path, where))
    if tag == "SimmSpline":
        return Function("spline", x=_floats(element.findtext("x"), path, where),
                        y=_floats(element.findtext("y"), path, where))
    if tag == "MultiplierFunction":
        inner = element.find("function")
        child = next(iter(inner)) if inner is not None and len(inner) else None
        if child is None:
            raise BigeError(f"{path}: {where}: MultiplierFunction without a function")
        base = _function(child, path, where)
        scale = float(element.findtext("scale") or 1.0)
        return Function(base.kind, base.coefficients, base.x, base.y, base.scale * scale)
    raise BigeError(f"{path}: {where}: unsupported function type {tag} "
                    "(bige reads Constant, LinearFunction, PolynomialFunction, SimmSpline, "
                    "MultiplierFunction)")


_ZERO = Function("constant", (0.0,))
_IDENTITY = Function("linear", (1.0, 0.0))


def _offsets(joint: ET.Element, path: Path) -> dict[str, tuple[str, Offset]]:
    """A joint's own PhysicalOffsetFrames: name -> (body it is attached to, offset)."""
    frames = {}
    for frame in joint.iter("PhysicalOffsetFrame"):
        parent = (frame.findtext("socket_parent") or "").strip().split("/")[-1]
        frames[frame.get("name", "")] = (
            parent,
            Offset(_floats(frame.findtext("translation"), path, "translation"),  # type: ignore
                   _floats(frame.findtext("orientation"), path, "orientation")),  # type: ignore
        )
    return frames


def _frame(name: str, frames: dict[str, tuple[str, Offset]]) -> tuple[str, Offset]:
    name = name.strip()
    if name in frames:
        return frames[name]
    return name.split("/")[-1], Offset()  # a body (or ground) used directly as the joint frame


def _joint(element: ET.Element, path: Path) -> Joint:
    name, kind = element.get("name", ""), element.tag
    frames = _offsets(element, path)
    parent, parent_offset = _frame(element.findtext("socket_parent_frame") or "", frames)
    child, child_offset = _frame(element.findtext("socket_child_frame") or "", frames)
    coords = [c.get("name", "") for c in element.iter("Coordinate")]
    zero = Axis((1.0, 0.0, 0.0), _ZERO)
    if kind == "CustomJoint":
        axes = []
        for ta in element.iter("TransformAxis"):
            where = f"joint {name} {ta.get('name')}"
            functions = [f for f in ta if f.tag not in ("coordinates", "axis")]
            if not functions:
                raise BigeError(f"{path}: {where}: no function")
            names = (ta.findtext("coordinates") or "").split()
            if len(names) > 1:
                raise BigeError(f"{path}: {where}: functions of several coordinates are not supported")
            axis = _floats(ta.findtext("axis"), path, where)
            axes.append(Axis(axis, _function(functions[0], path, where),  # type: ignore[arg-type]
                             names[0] if names else None))
        if len(axes) != 6:
            raise BigeError(f"{path}: joint {name}: expected 6 TransformAxis, found {len(axes)}")
        rotations, translations = tuple(axes[:3]), tuple(axes[3:])
    elif kind == "PinJoint":
        rotations = (Axis((0.0, 0.0, 1.0), _IDENTITY, coords[0]), zero, zero)
        translations = (zero, zero, zero)
    elif kind == "WeldJoint":
        rotations = translations = (zero, zero, zero)
    else:
        raise BigeError(f"{path}: joint {name}: {kind} is not supported "
                        "(bige reads CustomJoint, PinJoint and WeldJoint)")
    return Joint(name, kind.replace("Joint", "").lower(), parent, child, parent_offset,
                 child_offset, rotations, translations)  # type: ignore[arg-type]


def _body(element: ET.Element, path: Path) -> Body:
    name = element.get("name", "")
    scale = (1.0, 1.0, 1.0)
    mesh = element.find(".//Mesh")
    if mesh is not None and mesh.findtext("scale_factors"):
        scale = _floats(mesh.findtext("scale_factors"), path, f"body {name} scale_factors")
    return Body(
        name,
        float(element.findtext("mass") or 0.0),
        _floats(element.findtext("mass_center"), path, f"body {name} mass_center"),  # type: ignore
        _floats(element.findtext("inertia"), path, f"body {name} inertia"),
        scale,  # type: ignore[arg-type]
    )


# Foot contact points for models without contact spheres: the sphere centres of
# LaiArnoldModified2017_contacts.osim (opencap-processing, Apache-2.0) in the right calcn/toes
# frames of the generic model, radius 0.032 m; the left foot mirrors z. For a scaled model they are
# scaled with the foot's mesh scale factors, as OpenSim's scale tool scales the foot.
_GENERIC_FOOT_RIGHT = (
    ("s1", "calcn", (0.0020926478348704948, -0.01, -0.004211699839237763)),
    ("s2", "calcn", (0.16333229405263558, -0.01, -0.031605518401906396)),
    ("s3", "calcn", (0.1463974212961392, -0.01, 0.05683719490744469)),
    ("s4", "calcn", (0.07290600742617848, -0.01, 0.02901963283269722)),
    ("s5", "toes", (0.06604336817245036, -0.01, -0.02064989931298611)),
    ("s6", "toes", (0.04953252612933777, -0.01, 0.06808736281659178)),
)
FOOT_SPHERE_RADIUS = 0.032


def generic_foot_contacts(bodies: dict[str, Body]) -> tuple[ContactPoint, ...]:
    points = []
    for side, sign in (("r", 1.0), ("l", -1.0)):
        for name, segment, (x, y, z) in _GENERIC_FOOT_RIGHT:
            body = f"{segment}_{side}"
            sx, sy, sz = bodies[body].scale if body in bodies else (1.0, 1.0, 1.0)
            points.append(ContactPoint(f"{name}_{side}", body, (x * sx, y * sy, sign * z * sz),
                                       FOOT_SPHERE_RADIUS * sx))
    return tuple(points)


def read_skeleton(path: str | Path, foot_contacts: bool = True) -> Skeleton:
    """Parse an OpenSim model file into a Skeleton (raises BigeError naming the problem).

    foot_contacts: when the model has no contact spheres, add the generic foot points (scaled to
    the model's feet) so every skeleton has foot contact points."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except FileNotFoundError:
        raise BigeError(f"{path}: no such file") from None
    except ET.ParseError as err:
        raise BigeError(f"{path}: not a valid OpenSim model (XML error: {err})") from None
    model = root.find("Model")
    if model is None:
        raise BigeError(f"{path}: not an OpenSim model (no <Model> element)")

    bodies = {b.get("name", ""): _body(b, path) for b in model.iter("Body")}
    joint_set = model.find("JointSet/objects")
    if joint_set is None or not bodies:
        raise BigeError(f"{path}: the model has no bodies or no joints")
    joints = [_joint(j, path) for j in joint_set]

    # Order joints so that each parent body is placed before its children.
    placed, ordered = {"ground"}, []
    pending = list(joints)
    while pending:
        ready = [j for j in pending if j.parent in placed]
        if not ready:
            raise BigeError(f"{path}: joints {', '.join(j.name for j in pending)} do not connect "
                            "to ground")
        for joint in ready:
            if joint.child not in bodies:
                raise BigeError(f"{path}: joint {joint.name}: unknown child body {joint.child}")
            ordered.append(joint)
            placed.add(joint.child)
            pending.remove(joint)

    couplers = []
    for constraint in model.iter("CoordinateCouplerConstraint"):
        independent = (constraint.findtext("independent_coordinate_names") or "").split()
        holder = constraint.find("coupled_coordinates_function")
        if len(independent) != 1 or holder is None or not len(holder):
            raise BigeError(f"{path}: constraint {constraint.get('name')}: only couplers of one "
                            "coordinate are supported")
        couplers.append(Coupler((constraint.findtext("dependent_coordinate_name") or "").strip(),
                                independent[0], _function(next(iter(holder)), path,
                                                          f"constraint {constraint.get('name')}")))

    contacts = tuple(
        ContactPoint(s.get("name", ""), (s.findtext("socket_frame") or "").split("/")[-1],
                     _floats(s.findtext("location"), path, "location"),  # type: ignore[arg-type]
                     float(s.findtext("radius") or 0.0))
        for s in model.iter("ContactSphere")
    )
    if not contacts and foot_contacts and {"calcn_r", "calcn_l", "toes_r", "toes_l"} <= set(bodies):
        contacts = generic_foot_contacts(bodies)
    coordinates = tuple(c.get("name", "") for j in joint_set for c in j.iter("Coordinate"))
    return Skeleton(
        name=model.get("name", path.stem),
        bodies=tuple(bodies[j.child] for j in ordered),
        joints=tuple(ordered),
        couplers=tuple(couplers),
        coordinates=coordinates,
        contacts=contacts,
    )


__all__ = ["Skeleton", "Body", "Joint", "Axis", "Offset", "Function", "Coupler", "ContactPoint",
           "read_skeleton", "simm_spline", "simm_spline_coefficients"]


def default_skeleton() -> Skeleton:
    """OpenCap's generic LaiUhlrich2022 skeleton, shipped with the runtime
    (made by scripts/make_default_skeleton.py)."""
    from importlib.resources import files

    text = files("bige.runtime").joinpath("data/LaiUhlrich2022.skeleton.json").read_text()
    return Skeleton.from_json(text)


def load_skeleton(model: str | Path | None) -> Skeleton:
    """A skeleton from a .osim model, or the default one when `model` is None."""
    return default_skeleton() if model is None else read_skeleton(model)
