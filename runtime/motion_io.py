"""Read and write OpenSim .mot/.sto files in the dialects real recordings come in.

Dialects handled (REFERENCE §4): `inDegrees=yes/no` headers; old Storage headers (`name ...`,
`datacolumns`, `datarows`, `range`, `endheader ` with a trailing space) with no inDegrees line;
CRLF line endings; fields padded with spaces; trailing tabs; 33 or 35 coordinates in any column
order; OpenSim 4 state paths (`/jointset/hip_r/hip_flexion_r/value`); extra columns kept by name;
irregular time steps.

Units when the header does not say (old Storage files, which in practice hold degrees): the
reader takes degrees if any joint angle exceeds 2*pi in magnitude, or if reading the values as
radians would put more than 1 % of the joint-angle samples outside the model's coordinate ranges;
radians otherwise (values that fit the model's ranges as radians would be a motion of under 2
degrees as degrees). It logs a warning either way, and `in_degrees=` (CLI: --in-degrees /
--in-radians) overrides the guess.

The `_beta` (patella) columns are ignored on reading: they are tied to the knee angle. On writing
they are the knee angle in radians even under inDegrees=yes, as OpenSim expects.
"""

from __future__ import annotations

import logging
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .coordinates import BETA, COLUMNS_35, COORDINATES, INDEX, IS_ROTATION, MUSCLES, RANGES
from .errors import MotionFileError
from .motion import Motion

log = logging.getLogger("bige")


@dataclass(frozen=True)
class Table:
    """The raw content of an OpenSim storage file."""

    path: str
    name: str                    # the first header line (the table's name), may be empty
    header: dict[str, str]       # key -> value of the header lines, keys lower-cased
    labels: tuple[str, ...]      # column labels, the first is "time"
    data: np.ndarray             # (rows, columns) float64, all finite
    first_data_line: int         # 1-based line number of the first data row

    @property
    def in_degrees(self) -> bool | None:
        """The header's inDegrees flag, or None when the header has none."""
        value = self.header.get("indegrees")
        return None if value is None else value.strip().lower() == "yes"

    def column(self, label: str) -> np.ndarray:
        return self.data[:, self.labels.index(label)]


# ---------------------------------------------------------------- reading


def read_table(path: str | os.PathLike[str]) -> Table:
    """Parse an OpenSim .mot/.sto file. Raises MotionFileError naming the file, line and problem."""
    path = Path(path)
    lines = _read_lines(path)
    end = next((i for i, line in enumerate(lines) if line.strip().lower() == "endheader"), None)
    if end is None:
        raise MotionFileError(
            path, "no 'endheader' line: not an OpenSim motion or storage file", line=None
        )
    name, header = _parse_header(path, lines[:end])

    label_at = next((i for i in range(end + 1, len(lines)) if lines[i].strip()), None)
    if label_at is None:
        raise MotionFileError(path, "no column labels after 'endheader'", line=end + 1)
    labels = tuple(lines[label_at].split())
    if labels[0].lower() != "time":
        raise MotionFileError(
            path, f"first column is {labels[0]!r}, expected 'time'", line=label_at + 1
        )
    labels = ("time",) + labels[1:]
    seen: set[str] = set()
    for label in labels:
        if label in seen:
            raise MotionFileError(path, f"column {label!r} appears twice", line=label_at + 1)
        seen.add(label)

    rows = [(i + 1, lines[i].split()) for i in range(label_at + 1, len(lines)) if lines[i].strip()]
    if not rows:
        raise MotionFileError(path, "no data rows after the column labels", line=label_at + 1)
    for line_no, fields in rows:
        if len(fields) != len(labels):
            raise MotionFileError(
                path,
                f"row has {len(fields)} fields, expected {len(labels)} (one per column label); "
                "the file may be truncated",
                line=line_no,
            )
    data = _to_floats(path, labels, rows)
    _check_counts(path, lines[:end], header, n_rows=len(rows), n_columns=len(labels))

    time = data[:, 0]
    steps = np.diff(time)
    if np.any(steps <= 0):
        bad = int(np.argmax(steps <= 0)) + 1
        raise MotionFileError(
            path,
            f"time does not increase ({time[bad - 1]:g} s then {time[bad]:g} s)",
            line=rows[bad][0],
        )
    return Table(str(path), name, header, labels, data, rows[0][0])


def read_motion(path: str | os.PathLike[str], in_degrees: bool | None = None) -> Motion:
    """Read a motion file into a Motion (radians, metres, model coordinate order).

    in_degrees: override the file's unit flag (or the guess, when the file has none).
    """
    return motion_from_table(read_table(path), in_degrees)


def motion_from_table(table: Table, in_degrees: bool | None = None) -> Motion:
    """The Motion in a parsed table (see read_motion)."""
    columns = {_coordinate_name(label): i for i, label in enumerate(table.labels) if i > 0}
    found = [c for c in COORDINATES if c in columns]
    if not found:
        raise MotionFileError(
            table.path,
            "not a motion of the Lai-Arnold model: none of its coordinates is a column "
            f"(columns start {', '.join(table.labels[1:6])})",
        )
    missing = [c for c in COORDINATES if c not in columns]
    if missing:
        raise MotionFileError(
            table.path, f"missing {len(missing)} coordinate column(s): {', '.join(missing)}"
        )

    raw = table.data[:, [columns[c] for c in COORDINATES]]
    degrees = in_degrees if in_degrees is not None else table.in_degrees
    if degrees is None:
        degrees = _guess_degrees(raw)
        log.warning(
            "%s: the header has no inDegrees line; reading rotations as %s "
            "(override with in_degrees= or --in-degrees/--in-radians)",
            table.path, "degrees" if degrees else "radians",
        )
    q = raw.copy()
    if degrees:
        q[:, IS_ROTATION] = np.radians(q[:, IS_ROTATION])

    used = {columns[c] for c in COORDINATES} | {columns[b] for b in BETA if b in columns}
    extras = {
        label: table.data[:, i]
        for i, label in enumerate(table.labels)
        if i > 0 and i not in used
    }
    return Motion(table.data[:, 0], q, extras, name=Path(table.path).stem)


def _read_lines(path: Path) -> list[str]:
    try:
        blob = path.read_bytes()
    except FileNotFoundError:
        raise MotionFileError(path, "no such file") from None
    except IsADirectoryError:
        raise MotionFileError(path, "is a folder, not a motion file") from None
    except OSError as err:
        raise MotionFileError(path, f"cannot read: {err.strerror}") from None
    if not blob.strip():
        raise MotionFileError(path, "the file is empty", line=1)
    if b"\x00" in blob:
        raise MotionFileError(path, "binary data (NUL bytes): not a text motion file")
    try:
        text = blob.decode("utf-8")
    except UnicodeDecodeError:
        text = blob.decode("latin-1")  # headers of old Windows tools; numbers are ASCII anyway
    return text.splitlines()  # handles LF, CRLF and CR


def _parse_header(path: Path, lines: list[str]) -> tuple[str, dict[str, str]]:
    """key=value lines (new headers) and 'key value' lines (old Storage headers)."""
    name = ""
    header: dict[str, str] = {}
    for i, line in enumerate(lines):
        text = line.strip()
        if not text:
            continue
        if "=" in text:
            key, _, value = text.partition("=")
            header[key.strip().lower()] = value.strip()
        elif i == 0:
            name = text
            first, _, rest = text.partition(" ")
            if first.lower() == "name":  # old Storage: "name squats1"
                name = rest.strip()
        else:
            first, _, rest = text.partition(" ")
            if first.lower() in ("name", "datacolumns", "datarows", "range"):
                header[first.lower()] = rest.strip()
    flag = header.get("indegrees")
    if flag is not None and flag.strip().lower() not in ("yes", "no"):
        at = next(i for i, line in enumerate(lines) if "indegrees" in line.lower()) + 1
        raise MotionFileError(path, f"inDegrees must be 'yes' or 'no', not {flag!r}", line=at)
    return name, header


def _check_counts(
    path: Path, lines: list[str], header: dict[str, str], n_rows: int, n_columns: int
) -> None:
    """The header's row and column counts, where given, must match the data."""
    for keys, actual, what in (
        (("nrows", "datarows"), n_rows, "data rows"),
        (("ncolumns", "datacolumns"), n_columns, "columns (time included)"),
    ):
        for key in keys:
            if key not in header:
                continue
            at = next(
                (i + 1 for i, line in enumerate(lines) if line.strip().lower().startswith(key)),
                None,
            )
            try:
                stated = int(header[key])
            except ValueError:
                raise MotionFileError(
                    path, f"{key} is not a whole number: {header[key]!r}", line=at
                ) from None
            if stated != actual:
                raise MotionFileError(
                    path, f"header says {key}={stated} but the file has {actual} {what}", line=at
                )


def _to_floats(path: Path, labels: tuple[str, ...], rows: list[tuple[int, list[str]]]) -> np.ndarray:
    """Convert all fields at once; on failure find the first bad field for the message."""
    try:
        data = np.array([fields for _, fields in rows], dtype=np.float64)
    except ValueError:
        for line_no, fields in rows:
            for label, text in zip(labels, fields, strict=True):
                try:
                    float(text)
                except ValueError:
                    raise MotionFileError(
                        path, f"column {label!r}: {text!r} is not a number", line=line_no
                    ) from None
        raise  # unreachable: one field must have failed
    bad = ~np.isfinite(data)
    if bad.any():
        r, c = (int(v) for v in np.argwhere(bad)[0])
        raise MotionFileError(
            path, f"column {labels[c]!r}: {rows[r][1][c]!r} is not a finite number", line=rows[r][0]
        )
    return data


def _coordinate_name(label: str) -> str:
    """'/jointset/hip_r/hip_flexion_r/value' -> 'hip_flexion_r'; plain labels stay."""
    parts = label.strip("/").split("/")
    if len(parts) >= 3 and parts[0] == "jointset" and parts[-1] == "value":
        return parts[-2]
    return label


def _guess_degrees(raw: np.ndarray) -> bool:
    """Degrees when a joint angle exceeds 2*pi in magnitude (no joint of the model turns that
    far) or when reading the values as radians puts more than 1 % of the joint-angle samples
    outside the model's coordinate ranges (with a 20 % margin); radians otherwise."""
    joints = [INDEX[name] for name in RANGES]
    if np.abs(raw[:, joints]).max() > 2 * np.pi:
        return True
    outside = 0
    for name, (low, high) in RANGES.items():
        margin = 0.2 * (high - low)
        column = raw[:, INDEX[name]]
        outside += int(np.sum((column < low - margin) | (column > high + margin)))
    return outside > 0.01 * raw.shape[0] * len(joints)


# ---------------------------------------------------------------- writing

_HEADER_NOTE = (
    "Units are S.I. units (second, meters, Newtons, ...)\n"
    "If the header above contains a line with 'inDegrees', this indicates whether rotational "
    "values are in degrees (yes) or radians (no).\n"
)


def write_motion(
    motion: Motion,
    path: str | os.PathLike[str],
    in_degrees: bool = True,
    include_extras: bool = True,
) -> Path:
    """Write a .mot that OpenSim opens unchanged: OpenSim's header, 35 coordinate columns in
    model order with `knee_angle_*_beta` equal to the knee angle in radians (OpenSim does not
    convert the beta columns), then the extras. Written to a temporary file and renamed."""
    path = Path(path)
    values = motion.degrees() if in_degrees else motion.q.copy()
    columns: list[np.ndarray] = [motion.time]
    labels: list[str] = ["time"]
    for label in COLUMNS_35:
        labels.append(label)
        if label in BETA:
            columns.append(motion.q[:, INDEX[BETA[label]]])  # radians, always
        else:
            columns.append(values[:, INDEX[label]])
    if include_extras:
        for label, value in motion.extras.items():
            labels.append(label)
            columns.append(value)
    table = np.stack(columns, axis=1)

    head = (
        f"{motion.name or path.stem}\nversion=1\nnRows={table.shape[0]}\n"
        f"nColumns={table.shape[1]}\ninDegrees={'yes' if in_degrees else 'no'}\n\n"
        f"{_HEADER_NOTE}\nendheader\n" + "\t".join(labels) + "\n"
    )
    body = "\n".join("\t".join(f"{v:16.8f}" for v in row) for row in table) + "\n"
    atomic_write_text(path, head + body)
    return path


def write_table(path: str | os.PathLike[str], labels: list[str] | tuple[str, ...], table: np.ndarray,
                in_degrees: bool = False) -> Path:
    """A generic OpenSim storage file (time first), e.g. activations or ground reaction forces."""
    path = Path(path)
    if table.ndim != 2 or table.shape[1] != len(labels) or labels[0] != "time":
        raise ValueError("write_table needs (rows, columns) data and labels starting with 'time'")
    head = (f"{path.stem}\nversion=1\nnRows={table.shape[0]}\nnColumns={table.shape[1]}\n"
            f"inDegrees={'yes' if in_degrees else 'no'}\nendheader\n" + "\t".join(labels) + "\n")
    body = "\n".join("\t".join(f"{v:.8f}" for v in row) for row in table) + "\n"
    atomic_write_text(path, head + body)
    return path


def write_activations(path: str | os.PathLike[str], time: np.ndarray, activations: np.ndarray) -> Path:
    """Muscle activations (T, 80) with OpenSim's naming: one `<muscle>/activation` column each."""
    labels = ["time"] + [f"{m}/activation" for m in MUSCLES]
    return write_table(path, labels, np.column_stack([time, activations]))


def read_activations(path: str | os.PathLike[str]) -> np.ndarray:
    """(T, 80) activations from a file with `<muscle>/activation` (or bare muscle) columns."""
    table = read_table(path)
    columns = []
    for muscle in MUSCLES:
        for label in (f"{muscle}/activation", f"/forceset/{muscle}/activation", muscle):
            if label in table.labels:
                columns.append(table.column(label))
                break
        else:
            raise MotionFileError(path, f"no activation column for muscle {muscle}")
    return np.column_stack(columns)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: Path, text: str) -> None:
    """Write next to the target and rename, so no half-written file is ever left at `path`."""
    atomic_write_bytes(path, text.encode())


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write next to the target and rename, so no half-written file is ever left at `path`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o666 & ~_umask())       # mkstemp makes 0600; give the usual permissions
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
