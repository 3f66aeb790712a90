"""Forward kinematics of a Skeleton in numpy: coordinates -> every body's pose in the ground frame.

This is the project's single source of truth for forward kinematics: it is tested against
OpenSim's own results (../shared/data/reference), and the PyTorch layer used in training (and
exported to ONNX) is tested against it. Vectorised over all poses at once; the only Python loop
is over the model's 22 joints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .coordinates import COORDINATES
from .errors import BigeError
from .skeleton import Joint, Offset, Skeleton


@dataclass(frozen=True)
class Pose:
    """FK results for poses of shape S (any leading shape, e.g. (frames,) or (batch, frames)).

    body_positions:   S + (bodies, 3)      origin of each body frame in ground, metres
    body_rotations:   S + (bodies, 3, 3)   each body frame's orientation in ground
    joint_centers:    S + (joints, 3)      origin of each joint's child-side frame in ground
    contact_points:   S + (contacts, 3)    the skeleton's foot points in ground
    center_of_mass:   S + (3,)             whole-body centre of mass
    """

    body_positions: np.ndarray
    body_rotations: np.ndarray
    joint_centers: np.ndarray
    contact_points: np.ndarray
    center_of_mass: np.ndarray


def euler_xyz(angles: tuple[float, float, float] | np.ndarray) -> np.ndarray:
    """OpenSim's frame orientation: body-fixed X-Y-Z, R = Rx(a) Ry(b) Rz(c)."""
    a, b, c = angles
    return axis_rotation(np.array([1.0, 0, 0]), np.array(a)) @ axis_rotation(
        np.array([0, 1.0, 0]), np.array(b)) @ axis_rotation(np.array([0, 0, 1.0]), np.array(c))


def axis_rotation(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (angle.shape + (3, 3)) about a unit axis (Rodrigues' formula)."""
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    angle = np.asarray(angle, dtype=np.float64)
    x, y, z = axis
    cross = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    outer = np.outer(axis, axis)
    cos, sin = np.cos(angle)[..., None, None], np.sin(angle)[..., None, None]
    return cos * np.eye(3) + sin * cross + (1.0 - cos) * outer


def _offset_transform(offset: Offset) -> tuple[np.ndarray, np.ndarray]:
    return euler_xyz(offset.orientation), np.array(offset.translation, dtype=np.float64)


def coordinate_values(skeleton: Skeleton, q: np.ndarray, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """name -> values for every coordinate the joints use: the given ones plus the coupled ones."""
    values = {name: q[..., i] for i, name in enumerate(names)}
    for coupler in skeleton.couplers:
        if coupler.independent in values:
            values[coupler.dependent] = coupler.function(values[coupler.independent])
    return values


# Internally every pose quantity is stored "structure of arrays", with the poses last:
# rotations (3, 3, N) and vectors (3, N). Products of 3x3 matrices then run as a few long
# vectorised operations instead of N tiny matrix products (about 5x faster than (N, 3, 3) stacks).


def _rot_soa(axis: tuple[float, float, float], angle: np.ndarray) -> np.ndarray:
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    x, y, z = a
    cross = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    cos, sin = np.cos(angle), np.sin(angle)
    return (np.eye(3)[:, :, None] * cos + cross[:, :, None] * sin
            + np.outer(a, a)[:, :, None] * (1.0 - cos))


def _mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3, 3, N) x (3, 3, N)."""
    return (a[:, :, None, :] * b[None, :, :, :]).sum(axis=1)


def _mul_const(a: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(3, 3, N) x constant (3, 3)."""
    return np.einsum("ikn,kj->ijn", a, c)


def _apply(r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(3, 3, N) applied to (3, N) or to a constant (3,)."""
    if v.ndim == 1:
        return np.einsum("ikn,k->in", r, v)
    return (r * v[None, :, :]).sum(axis=1)


def _joint_motion(joint: Joint, values: dict[str, np.ndarray], n: int):
    """R_FM (3, 3, N) (None when the joint does not rotate), p_FM (3, N) (None when it does not
    translate): the joint's child frame M in its parent frame F."""
    rotation = None
    for axis in joint.rotations:
        angle = _axis_value(axis, values, n, joint)
        if axis.coordinate is None and not np.any(angle):
            continue
        r = _rot_soa(axis.axis, angle)
        rotation = r if rotation is None else _mul(rotation, r)
    translation = None
    for axis in joint.translations:
        amount = _axis_value(axis, values, n, joint)
        if axis.coordinate is None and not np.any(amount):
            continue
        direction = np.asarray(axis.axis, dtype=np.float64)
        step = (direction / np.linalg.norm(direction))[:, None] * amount[None, :]
        translation = step if translation is None else translation + step
    return rotation, translation


def _axis_value(axis, values, n: int, joint: Joint) -> np.ndarray:
    if axis.coordinate is None:
        return np.full(n, float(axis.function(np.zeros(()))))
    if axis.coordinate not in values:
        raise BigeError(f"joint {joint.name} needs coordinate {axis.coordinate}, which is not given")
    return axis.function(values[axis.coordinate])


def forward_kinematics(
    skeleton: Skeleton, q: np.ndarray, names: tuple[str, ...] = COORDINATES
) -> Pose:
    """Poses of every body for coordinates q (S + (len(names),)), radians and metres."""
    q = np.asarray(q, dtype=np.float64)
    if q.shape[-1] != len(names):
        raise BigeError(f"forward kinematics needs {len(names)} coordinates, got {q.shape[-1]}")
    shape = q.shape[:-1]
    flat = q.reshape(-1, q.shape[-1])
    n = flat.shape[0]
    values = coordinate_values(skeleton, flat, names)

    rotations: dict[str, np.ndarray] = {"ground": np.broadcast_to(np.eye(3)[:, :, None], (3, 3, n))}
    positions: dict[str, np.ndarray] = {"ground": np.zeros((3, n))}
    centers = []
    for joint in skeleton.joints:
        r_pf, p_pf = _offset_transform(joint.parent_offset)
        r_bm, p_bm = _offset_transform(joint.child_offset)
        r_gp, p_gp = rotations[joint.parent], positions[joint.parent]
        r_fm, p_fm = _joint_motion(joint, values, n)
        r_gf = _mul_const(r_gp, r_pf)                        # joint's parent frame in ground
        p_gf = p_gp + _apply(r_gp, p_pf)
        r_gm = r_gf if r_fm is None else _mul(r_gf, r_fm)    # joint's child frame in ground
        p_gm = p_gf if p_fm is None else p_gf + _apply(r_gf, p_fm)
        r_gb = _mul_const(r_gm, r_bm.T)                      # child body = M * inverse(offset)
        p_gb = p_gm - _apply(r_gb, p_bm)
        rotations[joint.child], positions[joint.child] = r_gb, p_gb
        centers.append(p_gm)

    names_b = skeleton.body_names
    body_r = np.stack([rotations[b] for b in names_b])               # (B, 3, 3, N)
    body_p = np.stack([positions[b] for b in names_b])               # (B, 3, N)
    masses = np.array([b.mass for b in skeleton.bodies])
    coms = np.array([b.mass_center for b in skeleton.bodies])
    com_world = body_p + np.einsum("bikn,bk->bin", body_r, coms)
    com = np.einsum("bin,b->ni", com_world, masses) / masses.sum()
    if skeleton.contacts:
        index = {b: i for i, b in enumerate(names_b)}
        which = np.array([index[c.body] for c in skeleton.contacts])
        local = np.array([c.location for c in skeleton.contacts])
        contacts = body_p[which] + np.einsum("cikn,ck->cin", body_r[which], local)
        contacts = contacts.transpose(2, 0, 1)
    else:
        contacts = np.zeros((n, 0, 3))
    nb, nj, nc = len(names_b), len(centers), contacts.shape[1]
    return Pose(
        body_p.transpose(2, 0, 1).reshape(shape + (nb, 3)),
        body_r.transpose(3, 0, 1, 2).reshape(shape + (nb, 3, 3)),
        np.stack(centers).transpose(2, 0, 1).reshape(shape + (nj, 3)),
        contacts.reshape(shape + (nc, 3)),
        com.reshape(shape + (3,)),
    )


def save_fk(path, motion, skeleton: Skeleton) -> None:  # type: ignore[no-untyped-def]
    """Write the FK of a Motion to an .npz (temporary name, then renamed):
    time (T,), bodies (B,), positions (T, B, 3), rotations (T, B, 3, 3), joints (J,),
    joint_centers (T, J, 3), contacts (C,), contact_positions (T, C, 3), contact_radius (C,),
    center_of_mass (T, 3); metres, ground frame."""
    import io

    from .motion_io import atomic_write_bytes

    pose = forward_kinematics(skeleton, motion.q)
    buffer = io.BytesIO()
    np.savez(
        buffer,
        time=motion.time,
        bodies=np.array(skeleton.body_names),
        positions=pose.body_positions,
        rotations=pose.body_rotations,
        joints=np.array([j.name for j in skeleton.joints]),
        joint_centers=pose.joint_centers,
        contacts=np.array([c.name for c in skeleton.contacts]),
        contact_positions=pose.contact_points,
        contact_radius=np.array([c.radius for c in skeleton.contacts]),
        center_of_mass=pose.center_of_mass,
    )
    atomic_write_bytes(path, buffer.getvalue())
