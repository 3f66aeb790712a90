"""Differentiable forward kinematics in PyTorch, built from a skeleton's layout.

forward(q, params): q (B, T, 33) coordinates, params (P,) the skeleton's numbers packed by
bige.runtime.fk_params.pack. The structure (parents, axes, function kinds) is fixed when the
module is built; the numbers are an input, so one module (and one exported fk.onnx) serves every
scaled model of the same structure. No Python loop over frames or samples: the loop is over the
22 joints and their axes, each step batched over all B*T poses.

The numpy implementation in bige.runtime.kinematics is the source of truth; tests bind the two.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor, nn

from bige.runtime.fk_params import FunctionSlot, Layout, pack
from bige.runtime.skeleton import Skeleton


class ForwardKinematics(nn.Module):
    """Outputs, each with leading shape (B, T): body positions (.., bodies, 3), body rotations
    (.., bodies, 3, 3), joint centres (.., joints, 3), foot points (.., contacts, 3), whole-body
    centre of mass (.., 3). Metres, ground frame."""

    def __init__(self, layout: Layout, params: np.ndarray | None = None) -> None:
        super().__init__()
        self.layout = layout
        default = torch.zeros(layout.size) if params is None else torch.as_tensor(params)
        self.register_buffer("default_params", default.to(torch.float32))
        # Constant 3x3 pieces of each axis rotation: R = cos I + sin K + (1 - cos) a a^T.
        axes = sorted({a.axis for j in layout.joints for a in j.rotations})
        self._axis_index = {axis: i for i, axis in enumerate(axes)}
        cross = torch.tensor([[[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]] for x, y, z in axes])
        outer = torch.tensor(np.array([np.outer(a, a) for a in axes]), dtype=torch.float32)
        self.register_buffer("axis_cross", cross.to(torch.float32))
        self.register_buffer("axis_outer", outer)
        directions = sorted({a.axis for j in layout.joints for a in j.translations})
        self._direction_index = {axis: i for i, axis in enumerate(directions)}
        self.register_buffer("directions", torch.tensor(directions, dtype=torch.float32))

    @classmethod
    def from_skeleton(cls, skeleton: Skeleton) -> ForwardKinematics:
        layout, params = pack(skeleton)
        return cls(layout, params)

    def forward(self, q: Tensor, params: Tensor | None = None) -> tuple[Tensor, ...]:
        p = self.default_params if params is None else params
        p = p.to(q.dtype)
        lead = q.shape[:-1]
        flat = q.reshape(-1, q.shape[-1])                            # (N, 33)
        n = flat.shape[0]
        values = [flat[:, i] for i in range(flat.shape[1])]
        for _, slot in self.layout.coupled:                          # the patella's beta
            values.append(self._function(slot, values, p, n))

        # Structure of arrays, poses last: a rotation is (3, 3, N), a position (3, N), and every
        # product is written out as broadcast multiply-adds. Batched (N, 3, 3) @ (N, 3, 3) products
        # become thousands of tiny GEMMs in onnxruntime; this layout made the search's pipeline
        # graph 3x faster (REFERENCE §5 measured the same on the full model).
        eye = torch.eye(3, dtype=q.dtype, device=q.device)[:, :, None]
        rotations: list[Tensor] = []
        positions: list[Tensor] = []
        centers: list[Tensor] = []
        for joint in self.layout.joints:
            if joint.parent < 0:
                r_gp, p_gp = eye, torch.zeros(3, 1, dtype=q.dtype, device=q.device)
            else:
                r_gp, p_gp = rotations[joint.parent], positions[joint.parent]
            r_pf = p[joint.parent_rotation : joint.parent_rotation + 9].reshape(3, 3, 1)
            t_pf = p[joint.parent_translation : joint.parent_translation + 3].reshape(3, 1)
            r_bm = p[joint.child_rotation : joint.child_rotation + 9].reshape(3, 3).T.reshape(3, 3, 1)
            t_bm = p[joint.child_translation : joint.child_translation + 3].reshape(3, 1)

            r_fm = eye
            for axis in joint.rotations:
                if axis.function.kind == "constant" and axis.function.source < 0:
                    angle = p[axis.function.start].expand(n)
                else:
                    angle = self._function(axis.function, values, p, n)
                r_fm = _mm(r_fm, self._rotation(axis.axis, angle))
            t_fm = torch.zeros(3, 1, dtype=q.dtype, device=q.device)
            for axis in joint.translations:
                direction = self.directions[self._direction_index[axis.axis]].to(q.dtype)
                t_fm = t_fm + self._function(axis.function, values, p, n)[None, :] * direction[:, None]

            r_gf = _mm(r_gp, r_pf)                                   # joint's parent frame in ground
            p_gf = p_gp + _mv(r_gp, t_pf)
            r_gm = _mm(r_gf, r_fm)                                   # joint's child frame in ground
            p_gm = p_gf + _mv(r_gf, t_fm)
            r_gb = _mm(r_gm, r_bm)                                   # child body = M * inverse(offset)
            p_gb = p_gm - _mv(r_gb, t_bm)
            rotations.append(r_gb.expand(3, 3, n))
            positions.append(p_gb.expand(3, n))
            centers.append(p_gm.expand(3, n))

        body_r = torch.stack(rotations)                              # (B, 3, 3, N)
        body_p = torch.stack(positions)                              # (B, 3, N)
        n_bodies = body_p.shape[0]
        masses = p[self.layout.masses : self.layout.masses + n_bodies]
        local_com = p[self.layout.mass_centers : self.layout.mass_centers + 3 * n_bodies].reshape(-1, 3)
        com_world = body_p + (body_r * local_com[:, None, :, None]).sum(dim=2)
        com = (com_world * masses[:, None, None]).sum(dim=0) / masses.sum()          # (3, N)
        which = list(self.layout.contact_bodies)
        if which:
            local = p[self.layout.contact_locations : self.layout.contact_locations + 3 * len(which)]
            local = local.reshape(-1, 3)
            contacts = body_p[which] + (body_r[which] * local[:, None, :, None]).sum(dim=2)   # (C, 3, N)
        else:
            contacts = torch.zeros(0, 3, n, dtype=q.dtype, device=q.device)
        return (
            body_p.permute(2, 0, 1).reshape(*lead, n_bodies, 3),
            body_r.permute(3, 0, 1, 2).reshape(*lead, n_bodies, 3, 3),
            torch.stack(centers).permute(2, 0, 1).reshape(*lead, len(centers), 3),
            contacts.permute(2, 0, 1).reshape(*lead, len(which), 3),
            com.T.reshape(*lead, 3),
        )

    def _rotation(self, axis: tuple[float, float, float], angle: Tensor) -> Tensor:
        """(3, 3, N) rotations about a unit axis: cos I + sin K + (1 - cos) a a^T."""
        k = self._axis_index[axis]
        cos, sin = torch.cos(angle), torch.sin(angle)
        eye = torch.eye(3, dtype=angle.dtype, device=angle.device)[:, :, None]
        cross = self.axis_cross[k].to(angle.dtype)[:, :, None]
        outer = self.axis_outer[k].to(angle.dtype)[:, :, None]
        return eye * cos + cross * sin + outer * (1 - cos)

    @staticmethod
    def _function(slot: FunctionSlot, values: list[Tensor], p: Tensor, n: int) -> Tensor:
        c = p[slot.start : slot.start + slot.size]
        if slot.kind == "constant":
            return c[0].expand(n)
        # an axis without a coordinate is its function's value at 0
        x = values[slot.source] if slot.source >= 0 else torch.zeros(n, dtype=p.dtype, device=p.device)
        if slot.kind in ("linear", "polynomial"):
            out = c[0].expand(n)
            for i in range(1, slot.size):                            # Horner
                out = out * x + c[i]
            return out
        # OpenSim's SimmSpline: cubic per interval, linear extrapolation with the end slopes
        knots = slot.size // 5
        xs, ys, b, cc, d = (c[i * knots : (i + 1) * knots] for i in range(5))
        k = (x[:, None] >= xs[None, 1:-1]).sum(dim=1)                # interval 0 .. knots-2
        onehot = (k[:, None] == torch.arange(knots - 1, device=x.device)[None, :]).to(x.dtype)
        dt = x[:, None] - xs[None, :-1]
        pieces = ys[:-1] + dt * (b[:-1] + dt * (cc[:-1] + dt * d[:-1]))
        inside = (onehot * pieces).sum(dim=1)
        below = ys[0] + (x - xs[0]) * b[0]
        above = ys[-1] + (x - xs[-1]) * b[-1]
        return torch.where(x < xs[0], below, torch.where(x > xs[-1], above, inside))


def _mm(a: Tensor, b: Tensor) -> Tensor:
    """Rotation products, poses last: (3, 3, N) x (3, 3, N) -> (3, 3, N) (N may be 1)."""
    return a[:, 0:1] * b[0:1] + a[:, 1:2] * b[1:2] + a[:, 2:3] * b[2:3]


def _mv(a: Tensor, v: Tensor) -> Tensor:
    """Rotation times vector, poses last: (3, 3, N) x (3, N) -> (3, N)."""
    return a[:, 0] * v[0:1] + a[:, 1] * v[1:2] + a[:, 2] * v[2:3]
