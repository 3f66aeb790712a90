"""bige's runtime: motion files, squat repetitions, and (numpy + onnxruntime only) guided search.

Importing this package never imports torch or onnx.
"""

from .coordinates import COORDINATES, MUSCLES, mirror_coordinates
from .errors import BigeError, MotionFileError
from .motion import Motion
from .motion_io import Table, read_motion, read_table, write_motion

__all__ = [
    "COORDINATES",
    "MUSCLES",
    "BigeError",
    "Motion",
    "MotionFileError",
    "Table",
    "mirror_coordinates",
    "read_motion",
    "read_table",
    "write_motion",
]
