"""Ground reaction forces estimated from the whole-body dynamics and the feet (numpy only).

Static optimisation needs ground reaction forces: without them the pelvis residual carries the
body weight and the vasti stay at their floor (REFERENCE §4). Squats are slow and both feet stay
planted, so the total force is m (a_com - g) and its line of action passes (nearly) through the
centre of mass; what remains is how the force is shared between the feet and where it acts:

- total force F(t) = m (a_com(t) - g), from the centre of mass of forward kinematics, low-pass
  filtered (6 Hz) before differentiating twice;
- split between the feet by the frontal-plane lever rule: the right foot carries the share w_r of
  the way the COM lies from the left foot centre towards the right one (clipped to [0, 1]);
- centre of pressure and free moment: from the moment balance about the COM,
  (cop - com) x F + free moment = dL/dt, with L the whole-body angular momentum about the COM
  from every body's mass, inertia and (filtered) motion, and the free moment about the vertical
  only; the centre of pressure is shared by both feet as an offset from their foot centres so
  the total moment is kept;
- the ground is the lowest point of the foot spheres over the trial.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bige.runtime.errors import BigeError
from bige.runtime.kinematics import forward_kinematics
from bige.runtime.motion import Motion
from bige.runtime.motion_io import Table, write_table
from bige.runtime.skeleton import Skeleton

GRAVITY = np.array([0.0, -9.80665, 0.0])

# Where each foot's load acts, in the calcaneus frame of the generic model (m; scaled with the
# foot). Calibrated on nimble_subject4's force plates: during its squats the measured centre of
# pressure sat a median 0.1-0.9 cm medial of the calcaneus origin (the contact spheres' centroid
# is 1.2 cm lateral and, with the toe spheres, 6 cm further forward). Only the medio-lateral
# value matters much: the fore-aft position comes from the moment balance.
FOOT_LOAD_POINT_RIGHT = (0.09, -0.01, -0.005)


@dataclass(frozen=True)
class GroundForces:
    """Per-foot ground reaction forces in the ground frame (N, m)."""

    time: np.ndarray          # (T,)
    force: np.ndarray         # (T, 2, 3) right, left
    point: np.ndarray         # (T, 2, 3) centre of pressure
    torque: np.ndarray        # (T, 2, 3) free moments

    @property
    def vertical(self) -> np.ndarray:
        return self.force[..., 1]


def _lowpass(signal: np.ndarray, rate: float, cutoff: float = 6.0) -> np.ndarray:
    from scipy.signal import butter, filtfilt

    b, a = butter(4, cutoff / (rate / 2.0))
    pad = min(3 * max(len(a), len(b)), signal.shape[0] - 1)
    return filtfilt(b, a, signal, axis=0, padlen=pad)


def estimate_grf(motion: Motion, skeleton: Skeleton, mass: float | None = None) -> GroundForces:
    """Estimated ground reaction forces for a motion in which both feet stay on the ground."""
    if not motion.is_regular:
        raise BigeError("estimate_grf needs a regular time grid: resample the motion first")
    if len(skeleton.contacts) == 0:
        raise BigeError("estimate_grf needs foot contact points in the skeleton")
    mass = skeleton.total_mass if mass is None else mass
    rate = motion.rate
    pose = forward_kinematics(skeleton, motion.q)
    com = _lowpass(pose.center_of_mass, rate)
    acc = np.gradient(np.gradient(com, 1 / rate, axis=0), 1 / rate, axis=0)
    total = mass * (acc - GRAVITY)                                       # (T, 3)

    radius = np.array([c.radius for c in skeleton.contacts])
    ground = float(np.percentile((pose.contact_points[..., 1] - radius).min(axis=1), 1))
    centers = np.stack([_foot_load_point(skeleton, pose, side) for side in "rl"], axis=1)
    centers[..., 1] = ground                                             # (T, 2, 3)

    across = centers[:, 0] - centers[:, 1]
    across[:, 1] = 0.0
    share = np.einsum("ti,ti->t", com - centers[:, 1], across) / np.einsum("ti,ti->t", across, across)
    share = np.clip(share, 0.0, 1.0)
    weights = np.stack([share, 1.0 - share], axis=1)                     # (T, 2)

    # moment balance about the COM: d x F + tau = dL/dt with d = cop - com on the ground plane
    ldot = np.gradient(angular_momentum(skeleton, pose, rate, com), 1 / rate, axis=0)
    dy = ground - com[:, 1]
    fx, fy, fz = total.T
    dz = (dy * fz - ldot[:, 0]) / fy
    dx = (ldot[:, 2] + dy * fx) / fy
    cop = com + np.stack([dx, dy, dz], axis=1)
    free = np.zeros_like(total)
    free[:, 1] = ldot[:, 1] - (dz * fx - dx * fz)                         # about the vertical
    shift = cop - np.einsum("tf,tfi->ti", weights, centers)
    points = centers + shift[:, None, :]
    points[..., 1] = ground
    force = weights[..., None] * total[:, None, :]
    torque = weights[..., None] * free[:, None, :]
    return GroundForces(motion.time.copy(), force, points, torque)


def _foot_load_point(skeleton: Skeleton, pose, side: str) -> np.ndarray:  # type: ignore[no-untyped-def]
    index = skeleton.body_names.index(f"calcn_{side}")
    x, y, z = FOOT_LOAD_POINT_RIGHT
    local = np.array([x, y, z if side == "r" else -z]) * np.array(skeleton.bodies[index].scale)
    return pose.body_positions[:, index] + pose.body_rotations[:, index] @ local


def angular_momentum(skeleton: Skeleton, pose, rate: float, com: np.ndarray) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Whole-body angular momentum about the COM (T, 3), from low-passed body motion."""
    total = np.zeros_like(com)
    dt = 1 / rate
    for b, body in enumerate(skeleton.bodies):
        rot = _lowpass(pose.body_rotations[:, b].reshape(-1, 9), rate).reshape(-1, 3, 3)
        local = np.array(body.mass_center)
        center = _lowpass(pose.body_positions[:, b] + pose.body_rotations[:, b] @ local, rate)
        velocity = np.gradient(center, dt, axis=0)
        spin = np.gradient(rot, dt, axis=0) @ np.swapaxes(rot, 1, 2)    # skew(omega)
        omega = np.stack([spin[:, 2, 1], spin[:, 0, 2], spin[:, 1, 0]], axis=1)
        ixx, iyy, izz, ixy, ixz, iyz = body.inertia
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        world = rot @ inertia @ np.swapaxes(rot, 1, 2)
        total += body.mass * np.cross(center - com, velocity) + np.einsum("tij,tj->ti", world, omega)
    return total


GRF_LABELS = tuple(
    f"{side}_ground_{kind}_{axis}"
    for side in "rl"
    for kind, axes in (("force_v", "xyz"), ("force_p", "xyz"), ("torque", "xyz"))
    for axis in axes
)


def write_grf(forces: GroundForces, path: Path) -> Path:
    """An OpenSim ExternalLoads data file (r_/l_ground_force_v*, _p*, r_/l_ground_torque_*)."""
    columns = [forces.time]
    for foot in range(2):
        for part in (forces.force, forces.point, forces.torque):
            columns.extend(part[:, foot, k] for k in range(3))
    return write_table(path, ("time",) + GRF_LABELS, np.column_stack(columns))


def measured_grf(table: Table) -> GroundForces:
    """Force-plate data in the nimblephysics layout (ground_force_<plate>_v*/p*/m*), one plate per
    foot: each plate is given to the foot whose side of the body its centre of pressure is on
    (the plate with the larger mean z, OpenSim's rightward axis, is the right foot)."""
    plates = sorted({label.split("_")[2] for label in table.labels if label.startswith("ground_force_")})
    loaded = []
    for plate in plates:
        force = np.column_stack([table.column(f"ground_force_{plate}_v{a}") for a in "xyz"])
        if np.abs(force).max() > 1.0:
            point = np.column_stack([table.column(f"ground_force_{plate}_p{a}") for a in "xyz"])
            torque = np.column_stack([table.column(f"ground_force_{plate}_m{a}") for a in "xyz"])
            loaded.append((force, point, torque))
    if len(loaded) != 2:
        raise BigeError(f"{table.path}: expected two loaded force plates (one per foot), found {len(loaded)}")
    loaded.sort(key=lambda plate: -np.median(plate[1][:, 2]))             # right foot first
    return GroundForces(table.data[:, 0].copy(),
                        np.stack([p[0] for p in loaded], axis=1),
                        np.stack([p[1] for p in loaded], axis=1),
                        np.stack([p[2] for p in loaded], axis=1))
