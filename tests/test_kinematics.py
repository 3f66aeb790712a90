"""Skeleton parsing and numpy forward kinematics against OpenSim's own results."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import data_path

from bige.runtime import read_motion
from bige.runtime.coordinates import mirror_coordinates
from bige.runtime.errors import BigeError
from bige.runtime.kinematics import forward_kinematics
from bige.runtime.skeleton import (
    Skeleton,
    default_skeleton,
    read_skeleton,
    simm_spline,
)

MODELS = [
    "models/LaiUhlrich2022.osim",
    "models/LaiArnoldModified2017_contacts.osim",
    "trials/nimble_subject4/manually_scaled.osim",
    "trials/addbiomechanics_expert1/hand_scaled.osim",
]
REFERENCES = [
    ("models/LaiUhlrich2022.osim", "reference/fk_reference_LaiUhlrich2022.json"),
    ("trials/nimble_subject4/manually_scaled.osim", "reference/fk_reference_subject4_scaled.json"),
]


def rotation_error_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    cos = (np.einsum("...ij,...ij->...", a, b) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def reference_poses(relative: str):
    ref = json.loads(data_path(relative).read_text())
    order = tuple(ref["coordinate_order"])
    poses = list(ref["poses"].values())
    q = np.array([[p["q"][c] for c in order] for p in poses])
    return order, poses, q


@pytest.mark.parametrize("model, reference", REFERENCES)
def test_fk_matches_opensim_reference(model: str, reference: str) -> None:
    skeleton = read_skeleton(data_path(model))
    order, poses, q = reference_poses(reference)
    pose = forward_kinematics(skeleton, q, order)
    names = skeleton.body_names
    origin = np.array([[p["body_origin"][n] for n in names] for p in poses])
    rotation = np.array([[p["body_R"][n] for n in names] for p in poses])
    joints = [j.name for j in skeleton.joints]
    child_frames = np.array([[p["joint_child_frame"][n] for n in joints] for p in poses])
    assert len(poses) >= 29
    assert np.abs(pose.body_positions - origin).max() <= 1e-3, "body origins within 1 mm"
    assert rotation_error_deg(pose.body_rotations, rotation).max() <= 0.1, "within 0.1 degree"
    assert np.abs(pose.joint_centers - child_frames).max() <= 1e-3
    # measured: 1e-12 m and 4e-6 degrees (arccos round-off): exact, not merely within tolerance
    assert np.abs(pose.body_positions - origin).max() < 1e-9


@pytest.mark.parametrize("model", MODELS)
def test_every_model_parses(model: str) -> None:
    skeleton = read_skeleton(data_path(model))
    assert len(skeleton.bodies) == 22 and len(skeleton.joints) == 22
    assert len(skeleton.coordinates) == 35
    assert {c.dependent for c in skeleton.couplers} == {"knee_angle_r_beta", "knee_angle_l_beta"}
    assert len(skeleton.contacts) == 12
    assert 50 < skeleton.total_mass < 90
    knee = next(j for j in skeleton.joints if j.name == "walker_knee_r")
    assert [a.coordinate for a in knee.rotations + knee.translations] == ["knee_angle_r"] * 6
    assert Skeleton.from_json(skeleton.to_json()) == skeleton  # plain data: JSON round trip


def test_default_skeleton_is_the_generic_model() -> None:
    shipped = default_skeleton()
    parsed = read_skeleton(data_path("models/LaiUhlrich2022.osim"))
    assert shipped == parsed


def test_unsupported_constructs_are_named(tmp_path: Path) -> None:
    text = data_path("models/LaiUhlrich2022.osim").read_text()
    ball = tmp_path / "ball.osim"
    ball.write_text(text.replace("<PinJoint name=\"ankle_r\">", "<BallJoint name=\"ankle_r\">", 1)
                    .replace("</PinJoint>", "</BallJoint>", 1))
    with pytest.raises(BigeError, match="ankle_r: BallJoint is not supported"):
        read_skeleton(ball)
    spline = tmp_path / "spline.osim"
    gcv = text.replace("<SimmSpline", "<GCVSpline", 1).replace("</SimmSpline>", "</GCVSpline>", 1)
    spline.write_text(gcv)
    with pytest.raises(BigeError, match="unsupported function type GCVSpline"):
        read_skeleton(spline)
    broken = tmp_path / "broken.osim"
    broken.write_text(text[:5000])
    with pytest.raises(BigeError, match="not a valid OpenSim model"):
        read_skeleton(broken)


def test_simm_spline_matches_opensim() -> None:
    opensim = pytest.importorskip("opensim", reason="the opensim extra is not installed")
    rng = np.random.default_rng(0)
    for n in (2, 3, 4, 7, 12):
        x = np.sort(rng.uniform(-2, 2, n)) + np.arange(n) * 0.1
        y = rng.normal(size=n)
        spline = opensim.SimmSpline()
        for xi, yi in zip(x, y, strict=True):
            spline.addPoint(float(xi), float(yi))
        at = np.linspace(x[0] - 0.5, x[-1] + 0.5, 97)
        theirs = np.array([spline.calcValue(opensim.Vector(1, float(v))) for v in at])
        np.testing.assert_allclose(simm_spline(x, y, at), theirs, atol=1e-12)


def test_com_and_foot_points_match_opensim() -> None:
    opensim = pytest.importorskip("opensim", reason="the opensim extra is not installed")
    path = data_path("models/LaiArnoldModified2017_contacts.osim")
    skeleton = read_skeleton(path)
    model = opensim.Model(str(path))
    state = model.initSystem()
    coords = model.getCoordinateSet()
    motion = read_motion(data_path("trials/opencap-processing_squat/squats1_videoAndMocap.mot"))
    frames = motion.q[::80]
    pose = forward_kinematics(skeleton, frames)
    spheres = {c.name: c for c in skeleton.contacts}
    for k, q in enumerate(frames):
        for i, name in enumerate(motion_names()):
            coords.get(name).setValue(state, float(q[i]), False)
        for side in "rl":
            knee = coords.get(f"knee_angle_{side}").getValue(state)
            coords.get(f"knee_angle_{side}_beta").setValue(state, knee, False)
        model.realizePosition(state)
        com = model.calcMassCenterPosition(state).to_numpy()
        np.testing.assert_allclose(pose.center_of_mass[k], com, atol=1e-9)
        geometry = model.getContactGeometrySet()
        for g in range(geometry.getSize()):
            sphere = geometry.get(g)
            if sphere.getName() not in spheres:
                continue
            where = sphere.getFrame().findStationLocationInGround(state, sphere.get_location())
            c = list(spheres).index(sphere.getName())
            np.testing.assert_allclose(pose.contact_points[k, c], where.to_numpy(), atol=1e-9)


def motion_names() -> tuple[str, ...]:
    from bige.runtime.coordinates import COORDINATES

    return COORDINATES


def _swap(name: str) -> str:
    return name[:-2] + {"_r": "_l", "_l": "_r"}[name[-2:]] if name[-2:] in ("_r", "_l") else name


@pytest.mark.parametrize("model, bound_mm", [("models/LaiUhlrich2022.osim", 1e-6),
                                             ("trials/addbiomechanics_expert1/hand_scaled.osim", 12.0),
                                             ("trials/nimble_subject4/manually_scaled.osim", 10.0)])
def test_fk_of_mirrored_motion_is_the_reflection(model: str, bound_mm: float) -> None:
    """FK(mirror(q)) = reflect(FK(q)) across the sagittal plane with sides swapped. The generic
    model is exactly symmetric; the scaled models are not (each side was scaled on its own:
    measured up to 10.3 mm at the feet of hand_scaled.osim, 8.6 mm for manually_scaled.osim)."""
    skeleton = read_skeleton(data_path(model))
    motion = read_motion(data_path("trials/addbiomechanics_expert1/squatsAsym1.mot"))
    a = forward_kinematics(skeleton, motion.q)
    b = forward_kinematics(skeleton, mirror_coordinates(motion.q))
    reflect = np.diag([1.0, 1.0, -1.0])
    names = skeleton.body_names
    perm = [names.index(_swap(n)) for n in names]
    error = np.linalg.norm(b.body_positions - a.body_positions[:, perm] @ reflect, axis=-1)
    assert error.max() * 1000 <= bound_mm
    # the trunk and pelvis are mirrored exactly in every model
    for body in ("pelvis", "torso"):
        assert error[:, names.index(body)].max() < 1e-9


def test_bige_fk_command_without_torch(tmp_path: Path) -> None:
    trial = data_path("trials/addbiomechanics_expert1/squats1.mot")
    model = data_path("trials/addbiomechanics_expert1/hand_scaled.osim")
    out = tmp_path / "fk.npz"
    code = ("import sys; from bige.runtime.cli import main\n"
            "try:\n    main(sys.argv[1:])\nexcept SystemExit as e:\n    assert e.code == 0, e.code\n"
            "assert 'torch' not in sys.modules and 'onnx' not in sys.modules\n")
    run = subprocess.run([sys.executable, "-c", code, "fk", str(trial), "--model", str(model),
                          "--out", str(out)], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    data = np.load(out)
    frames = read_motion(trial).n_frames
    assert data["positions"].shape == (frames, 22, 3)
    assert data["contact_positions"].shape == (frames, 12, 3)
    assert data["center_of_mass"].shape == (frames, 3)
    assert list(data["bodies"])[:2] == ["pelvis", "femur_r"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
