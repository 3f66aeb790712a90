"""Shared test fixtures. The real data lives outside the project (never committed): this file is
the one place that finds it. Set BIGE_SHARED_DATA to point elsewhere; without it tests that need
the data are skipped with a message saying where they looked (and fail under CI, which has it)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SHARED_DATA = Path(os.environ.get("BIGE_SHARED_DATA", REPO.parent / "shared" / "data"))

# The squat trials of ../shared/data (one IK version per recording is enough for most tests).
SQUAT_TRIALS = [
    "trials/opencap-processing_squat/squats1_videoAndMocap.mot",
    "trials/nimble_subject4/IK/squats1_manual_scaling_ik.mot",
    "trials/nimble_subject4/IK/squatsAsym1_manual_scaling_ik.mot",
    "trials/nimble_subject4/IK/squats1_ik.mot",
    "trials/nimble_subject4/IK/squatsAsym1_ik.mot",
    "trials/addbiomechanics_expert1/squats1.mot",
    "trials/addbiomechanics_expert1/squatsAsym1.mot",
]


def data_path(relative: str) -> Path:
    """A path inside the shared data folder; skips (or fails under CI) when it is missing."""
    path = SHARED_DATA / relative
    if not path.exists():
        message = (f"shared data not found: {path} (set BIGE_SHARED_DATA to the folder that "
                   "holds MANIFEST.md)")
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    return path


@pytest.fixture
def shared_data() -> Path:
    return data_path("MANIFEST.md").parent


@pytest.fixture
def squat_file() -> Path:
    """A real 100 Hz squat trial in degrees with 35 columns and CRLF line endings."""
    return data_path(SQUAT_TRIALS[0])


@pytest.fixture(scope="session")
def tiny_bundle(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A bundle trained for a few steps by the project's own code (needs the train extra)."""
    pytest.importorskip("torch", reason="building the test bundle needs the train extra")
    from bundle_fixture import make_tiny_bundle

    return make_tiny_bundle(tmp_path_factory.mktemp("tiny"))
