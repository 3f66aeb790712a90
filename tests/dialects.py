"""Write a motion in the dialects real .mot files come in (REFERENCE §4), for the reader's tests.
Written by hand here, not with bige's writer, so the reader is tested against other writers."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bige.runtime.coordinates import BETA, COLUMNS_35, COORDINATES, INDEX, IS_ROTATION
from bige.runtime.motion import Motion


def columns(motion: Motion, degrees: bool, with_beta: bool, order: list[str] | None = None):
    """(labels, table) with the beta columns in radians whatever `degrees` says."""
    values = motion.degrees() if degrees else motion.q
    names = list(COLUMNS_35 if with_beta else COORDINATES)
    if order is not None:
        names = order
    cols = []
    for name in names:
        if name in BETA:
            cols.append(motion.q[:, INDEX[BETA[name]]])
        else:
            cols.append(values[:, INDEX[name]])
    labels = ["time"] + names + list(motion.extras)
    table = np.column_stack([motion.time, *cols, *motion.extras.values()])
    return labels, table


def write(
    motion: Motion,
    path: Path,
    *,
    header: str = "new",         # "new" (inDegrees line), "storage" (old, no inDegrees), "none-flag"
    degrees: bool = True,
    with_beta: bool = True,
    order: list[str] | None = None,
    newline: str = "\n",
    pad: bool = False,
    trailing_tab: bool = False,
    labels_override: list[str] | None = None,
) -> Path:
    labels, table = columns(motion, degrees, with_beta, order)
    if labels_override is not None:
        labels = labels_override
    if header == "new":
        head = [motion.name or "motion", "version=1", f"nRows={len(table)}",
                f"nColumns={len(labels)}", f"inDegrees={'yes' if degrees else 'no'}", "endheader"]
    elif header == "storage":
        head = [f"name {motion.name or 'motion'}", f"datacolumns {len(labels)}",
                f"datarows {len(table)}", f"range {table[0, 0]:.6f} {table[-1, 0]:.6f}",
                "endheader "]
    else:
        head = ["Coordinates", "version=1", f"nRows={len(table)}", f"nColumns={len(labels)}",
                "endheader"]
    fmt = "{:16.8f}" if pad else "{:.10g}"
    rows = []
    for row in table:
        text = "\t".join(fmt.format(v) for v in row)
        rows.append(text + ("\t" if trailing_tab else ""))
    lines = head + ["\t".join(labels) + ("\t" if trailing_tab else "")] + rows
    path.write_bytes((newline.join(lines) + newline).encode())
    return path


LEFT_FIRST = [c for c in COORDINATES if c.endswith("_l")] + [
    c for c in COORDINATES if not c.endswith("_l")
]

__all__ = ["write", "columns", "LEFT_FIRST", "IS_ROTATION"]
