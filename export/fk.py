"""Export the forward-kinematics layer to ONNX: inputs q (batch, frames, 33) and the skeleton's
packed numbers (params), so the runtime can feed a subject's scaled skeleton to the same graph."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from bige.runtime.fk_params import pack
from bige.runtime.skeleton import Skeleton
from bige.training.fk import ForwardKinematics

FK_OUTPUTS = ("body_positions", "body_rotations", "joint_centers", "contact_points", "center_of_mass")
OPSET = 18


def export_fk(skeleton: Skeleton, path: Path) -> dict:
    """Write fk.onnx; returns what a bundle manifest needs to know about it."""
    layout, params = pack(skeleton)
    module = ForwardKinematics(layout, params).eval()
    # batch >= 2 and frames >= 2 in the example, so neither axis is frozen at 1
    q = torch.zeros(2, 3, len(layout.coordinates))
    p = torch.tensor(params, dtype=torch.float32)
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    dims = {0: "batch", 1: "frames"}
    torch.onnx.export(
        module, (q, p), str(tmp), dynamo=False, opset_version=OPSET,
        input_names=["q", "params"], output_names=list(FK_OUTPUTS),
        dynamic_axes={"q": dims} | {name: dims for name in FK_OUTPUTS},
    )
    tmp.replace(path)
    return {"signature": layout.signature(), "n_params": int(params.size), "opset": OPSET,
            "inputs": ["q", "params"], "outputs": list(FK_OUTPUTS),
            "default_params": np.asarray(params, dtype=np.float32)}
