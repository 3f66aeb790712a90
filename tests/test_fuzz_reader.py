"""Property-based test: mutated real files make the reader either succeed or raise the project's
own MotionFileError, never anything else (IndexError, ValueError, UnicodeError, ...)."""

from __future__ import annotations

import re
import tempfile
from pathlib import Path

import numpy as np
import pytest
from conftest import SQUAT_TRIALS, data_path
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bige.runtime import Motion, MotionFileError, read_motion

SNIPPETS = ["nan", "inf", "-", "abc", "\t", "\t\t", " ", "\n", "\r\n", "endheader", "=",
            "inDegrees=no", "nRows=7", "nColumns=1", "time", "1e400", "0x1F", "é", "\x00", ","]


def _sample(relative: str, rows: int = 40) -> bytes:
    """The header and the first rows of a real trial: small enough to fuzz quickly."""
    lines = data_path(relative).read_bytes().splitlines(keepends=True)
    end = next(i for i, line in enumerate(lines) if line.strip().lower() == b"endheader")
    head, body = lines[: end + 2], lines[end + 2 : end + 2 + rows]
    text = b"".join(head + body)
    return re.sub(rb"nRows=\d+", b"nRows=%d" % len(body), text)


@st.composite
def mutated(draw: st.DrawFn, originals: list[bytes]) -> bytes:
    data = bytearray(draw(st.sampled_from(originals)))
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["delete", "insert", "truncate", "line", "swap", "byte"]))
        n = len(data)
        if n == 0:
            break
        at = draw(st.integers(0, n - 1))
        if kind == "delete":
            del data[at : at + draw(st.integers(1, 200))]
        elif kind == "insert":
            data[at:at] = draw(st.sampled_from(SNIPPETS)).encode()
        elif kind == "truncate":
            del data[at:]
        elif kind == "byte":
            data[at] = draw(st.integers(0, 255))
        else:
            lines = bytes(data).splitlines(keepends=True)
            i, j = draw(st.integers(0, len(lines) - 1)), draw(st.integers(0, len(lines) - 1))
            if kind == "line":
                lines[i] = draw(st.sampled_from(SNIPPETS)).encode() + b"\n"
            else:
                lines[i], lines[j] = lines[j], lines[i]
            data = bytearray(b"".join(lines))
    return bytes(data)


@pytest.fixture(scope="module")
def originals() -> list[bytes]:
    return [_sample(SQUAT_TRIALS[0]), _sample(SQUAT_TRIALS[3]), _sample(SQUAT_TRIALS[5])]


def test_mutated_real_files_raise_only_motion_file_error(originals: list[bytes]) -> None:
    folder = Path(tempfile.mkdtemp())
    outcomes = {"read": 0, "refused": 0}

    @settings(max_examples=400, deadline=None, suppress_health_check=list(HealthCheck))
    @given(mutated(originals))
    def check(blob: bytes) -> None:
        path = folder / "fuzz.mot"
        path.write_bytes(blob)
        try:
            motion = read_motion(path)
        except MotionFileError as err:
            assert str(path) in str(err)
            outcomes["refused"] += 1
            return
        assert isinstance(motion, Motion) and np.isfinite(motion.q).all()
        outcomes["read"] += 1

    check()
    print(outcomes)
    assert outcomes["refused"] > 0 and outcomes["read"] > 0  # the mutations do reach the error paths
