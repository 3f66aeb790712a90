"""The PyTorch FK layer against the numpy source of truth, and its ONNX export."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import data_path
from test_kinematics import REFERENCES, reference_poses

from bige.runtime.fk_params import pack
from bige.runtime.kinematics import forward_kinematics
from bige.runtime.skeleton import default_skeleton, read_skeleton

torch = pytest.importorskip("torch", reason="the train extra (torch) is not installed")
from bige.training.fk import ForwardKinematics  # noqa: E402


def _numpy(pose):  # type: ignore[no-untyped-def]
    return (pose.body_positions, pose.body_rotations, pose.joint_centers, pose.contact_points,
            pose.center_of_mass)


@pytest.mark.parametrize("model, reference", REFERENCES)
def test_torch_fk_equals_numpy_fk(model: str, reference: str) -> None:
    skeleton = read_skeleton(data_path(model))
    order, _, q = reference_poses(reference)
    layout, params = pack(skeleton)
    module = ForwardKinematics(layout, params).double()
    q = q[None]                                                  # (1, poses, 33)
    ours = module(torch.tensor(q), torch.tensor(params))
    truth = _numpy(forward_kinematics(skeleton, q))
    for a, b in zip(ours, truth, strict=True):
        assert a.shape == b.shape
        np.testing.assert_allclose(a.numpy(), b, atol=1e-12)


def test_one_module_serves_a_scaled_skeleton() -> None:
    generic = default_skeleton()
    scaled = read_skeleton(data_path("trials/addbiomechanics_expert1/hand_scaled.osim"))
    layout, _ = pack(generic)
    layout_scaled, params_scaled = pack(scaled)
    assert layout_scaled.signature() == layout.signature()
    module = ForwardKinematics(layout).double()                  # built from the generic layout
    q = np.random.default_rng(2).normal(scale=0.4, size=(3, 8, 33))
    ours = module(torch.tensor(q), torch.tensor(params_scaled))
    np.testing.assert_allclose(ours[0].numpy(), forward_kinematics(scaled, q).body_positions, atol=1e-12)


def test_fk_is_differentiable_and_batched() -> None:
    module = ForwardKinematics.from_skeleton(default_skeleton()).double()
    q = torch.tensor(np.random.default_rng(3).normal(scale=0.3, size=(2, 3, 33)), requires_grad=True)
    # gradients of the foot points (which depend on every leg joint) against finite differences
    assert torch.autograd.gradcheck(lambda x: module(x)[3][..., 1].sum(-1), (q[:1, :2],),
                                    eps=1e-6, atol=1e-5)
    single = module(q[1:2, 2:3])[0]
    np.testing.assert_allclose(module(q)[0][1:2, 2:3].detach(), single.detach(), atol=1e-12)


def test_onnx_export_parity(tmp_path: Path) -> None:
    ort = pytest.importorskip("onnxruntime")
    from bige.export.fk import FK_OUTPUTS, export_fk

    info = export_fk(default_skeleton(), tmp_path / "fk.onnx")
    session = ort.InferenceSession(str(tmp_path / "fk.onnx"), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["q", "params"]
    scaled = read_skeleton(data_path("trials/nimble_subject4/manually_scaled.osim"))
    layout, params = pack(scaled)
    assert layout.signature() == info["signature"]
    motion_q = np.random.default_rng(4).normal(scale=0.4, size=(5, 17, 33)).astype(np.float32)
    for q in (motion_q, motion_q[:1, :4]):                       # dynamic batch and frames
        outputs = session.run(list(FK_OUTPUTS), {"q": q, "params": params.astype(np.float32)})
        truth = _numpy(forward_kinematics(scaled, q.astype(np.float64)))
        for name, a, b in zip(FK_OUTPUTS, outputs, truth, strict=True):
            assert a.shape == b.shape, name
            assert np.abs(a - b).max() <= 1e-5, name           # metres (rotations: unitless)
