"""Reading and writing OpenSim motion files: every shared trial, every dialect, every bad input."""

from __future__ import annotations

import logging
from pathlib import Path

import dialects
import numpy as np
import pytest
from conftest import SHARED_DATA, data_path

from bige.runtime import COORDINATES, MotionFileError, read_motion, read_table, write_motion
from bige.runtime.coordinates import INDEX, IS_ROTATION
from bige.runtime.motion import Motion

ALL_TRIALS = sorted(
    str(p.relative_to(SHARED_DATA)) for p in (SHARED_DATA / "trials").rglob("*.mot")
) or ["trials/MISSING"]


@pytest.mark.parametrize("relative", ALL_TRIALS)
def test_every_shared_trial_loads(relative: str) -> None:
    path = data_path(relative)
    if "/ID/" in relative:  # measured force plates: a table, not kinematics
        table = read_table(path)
        assert table.labels[0] == "time" and table.data.shape[1] == 28
        return
    motion = read_motion(path)
    assert motion.q.shape == (motion.n_frames, 33)
    assert motion.rate == pytest.approx(100.0, rel=1e-3)
    knee = np.degrees(motion.q[:, [INDEX["knee_angle_r"], INDEX["knee_angle_l"]]])
    assert 30 < knee.max() < 140, "knee flexion in a plausible range: units were read right"
    assert 0.5 < motion.coordinate("pelvis_ty").mean() < 1.6, "pelvis height in metres"


def test_two_ik_versions_agree_in_units() -> None:
    """nimble_subject4's trials processed by two IK pipelines: degrees/35 columns vs
    radians/33 columns. They are different IK solutions (up to a few degrees apart at the knee),
    so a unit error (a factor of 57) or a column-order error would show at once."""
    for trial in ("squats1", "squatsAsym1"):
        a = read_motion(data_path(f"trials/nimble_subject4/IK/{trial}_ik.mot"))
        b = read_motion(data_path(f"trials/nimble_subject4/IK/{trial}_manual_scaling_ik.mot"))
        np.testing.assert_allclose(a.time, b.time)
        for name in ("knee_angle_r", "knee_angle_l", "hip_flexion_r", "hip_flexion_l"):
            x, y = np.degrees(a.coordinate(name)), np.degrees(b.coordinate(name))
            assert np.corrcoef(x, y)[0, 1] > 0.99, name
            assert np.ptp(x) / np.ptp(y) == pytest.approx(1.0, abs=0.1), name
            assert np.median(np.abs(x - y)) < 5.0, name


@pytest.fixture
def reference(squat_file: Path) -> Motion:
    return read_motion(squat_file)


def _same(a: Motion, b: Motion, atol: float = 1e-7) -> None:
    np.testing.assert_allclose(a.time, b.time, atol=1e-9)
    np.testing.assert_allclose(a.q, b.q, atol=atol)


@pytest.mark.parametrize(
    "variant",
    [
        dict(degrees=False),
        dict(newline="\r\n", pad=True),
        dict(trailing_tab=True),
        dict(pad=True, trailing_tab=True, newline="\r\n"),
        dict(with_beta=False),
        dict(with_beta=False, degrees=False),
        dict(order=dialects.LEFT_FIRST),
        dict(order=list(reversed(dialects.LEFT_FIRST)), degrees=False),
    ],
    ids=["radians", "crlf-padded", "trailing-tabs", "all-at-once", "33-columns",
         "33-columns-radians", "left-first", "reversed-radians"],
)
def test_dialects_read_the_same(reference: Motion, tmp_path: Path, variant: dict) -> None:
    path = dialects.write(reference, tmp_path / "x.mot", **variant)
    _same(read_motion(path), reference)


def test_opensim4_state_labels(reference: Motion, tmp_path: Path) -> None:
    labels, _ = dialects.columns(reference, True, False)
    joint = {c: c.rsplit("_", 1)[0] for c in COORDINATES}
    paths = ["time"] + [f"/jointset/{joint[c]}/{c}/value" for c in labels[1:]]
    path = dialects.write(reference, tmp_path / "x.sto", with_beta=False, labels_override=paths)
    _same(read_motion(path), reference)


def test_extra_columns_are_kept_by_name(reference: Motion, tmp_path: Path) -> None:
    activation = np.linspace(0.01, 0.6, reference.n_frames)
    with_extra = reference.with_(extras={"vasmed_r/activation": activation})
    back = read_motion(dialects.write(with_extra, tmp_path / "x.mot"))
    np.testing.assert_allclose(back.extras["vasmed_r/activation"], activation, atol=1e-9)
    assert list(back.extras) == ["vasmed_r/activation"]


def test_old_storage_header_guesses_degrees_and_warns(
    reference: Motion, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    path = dialects.write(reference, tmp_path / "old.mot", header="storage", degrees=True)
    with caplog.at_level(logging.WARNING, logger="bige"):
        motion = read_motion(path)
    _same(motion, reference)
    assert "no inDegrees line" in caplog.text and "degrees" in caplog.text


def test_missing_flag_with_radians_is_guessed_radians(reference: Motion, tmp_path: Path) -> None:
    path = dialects.write(reference, tmp_path / "old.mot", header="none-flag", degrees=False)
    _same(read_motion(path), reference)


def test_units_override(reference: Motion, tmp_path: Path) -> None:
    path = dialects.write(reference, tmp_path / "old.mot", header="storage", degrees=True)
    forced = read_motion(path, in_degrees=False)  # the user says radians: no conversion
    np.testing.assert_allclose(forced.q[:, IS_ROTATION], reference.degrees()[:, IS_ROTATION],
                               atol=1e-6)


@pytest.mark.parametrize("rate", [50.0, 60.0])
def test_other_rates_and_irregular_steps(reference: Motion, tmp_path: Path, rate: float) -> None:
    resampled = reference.resample(rate)
    back = read_motion(dialects.write(resampled, tmp_path / "r.mot"))
    assert back.rate == pytest.approx(rate, rel=1e-6)
    _same(back, resampled, atol=1e-6)

    jitter = np.random.default_rng(0).uniform(-0.3, 0.3, reference.n_frames) / 100
    jitter[0] = jitter[-1] = 0.0
    irregular = reference.at_times(reference.time + jitter)
    back = read_motion(dialects.write(irregular, tmp_path / "i.mot"))
    assert not back.is_regular
    _same(back, irregular, atol=1e-6)


# ---------------------------------------------------------------- writing


def test_write_then_read_round_trip(reference: Motion, tmp_path: Path) -> None:
    for in_degrees in (True, False):
        path = write_motion(reference, tmp_path / f"out_{in_degrees}.mot", in_degrees=in_degrees)
        _same(read_motion(path), reference, atol=1e-7)
    assert not list(tmp_path.glob(".*tmp")), "no temporary files left behind"


def test_written_file_has_opensim_header_and_beta_in_radians(
    reference: Motion, tmp_path: Path
) -> None:
    path = write_motion(reference, tmp_path / "out.mot")
    table = read_table(path)
    assert table.in_degrees is True
    assert len(table.labels) == 36 and table.header["ncolumns"] == "36"
    assert table.header["nrows"] == str(reference.n_frames)
    for side in "rl":
        beta = table.column(f"knee_angle_{side}_beta")
        np.testing.assert_allclose(beta, reference.coordinate(f"knee_angle_{side}"), atol=1e-7)
        np.testing.assert_allclose(
            table.column(f"knee_angle_{side}"),
            np.degrees(reference.coordinate(f"knee_angle_{side}")), atol=1e-6)


def test_opensim_reads_what_bige_writes(reference: Motion, tmp_path: Path) -> None:
    opensim = pytest.importorskip("opensim", reason="the opensim extra is not installed")
    motion = reference.with_(extras={"vasmed_r/activation": np.full(reference.n_frames, 0.3)})
    path = write_motion(motion, tmp_path / "out.mot")
    table = opensim.TimeSeriesTable(str(path))
    labels = list(table.getColumnLabels())
    ours = read_table(path)
    assert labels == list(ours.labels[1:])
    assert table.getTableMetaDataAsString("inDegrees") == "yes"
    times = np.array(table.getIndependentColumn())
    values = table.getMatrix().to_numpy()
    np.testing.assert_allclose(times, ours.data[:, 0], atol=1e-12)
    np.testing.assert_allclose(values, ours.data[:, 1:], atol=1e-12)
    # and what OpenSim read is our motion: degrees for rotations, radians for the betas
    np.testing.assert_allclose(values[:, labels.index("knee_angle_r")],
                               np.degrees(reference.coordinate("knee_angle_r")), atol=1e-6)
    np.testing.assert_allclose(values[:, labels.index("knee_angle_r_beta")],
                               reference.coordinate("knee_angle_r"), atol=1e-7)


def test_failed_write_leaves_nothing(reference: Motion, tmp_path: Path) -> None:
    target = tmp_path / "out.mot"
    broken = reference.with_(extras={"bad": np.zeros(reference.n_frames)})
    object.__setattr__(broken, "extras", {"bad": np.zeros(3)})  # inconsistent on purpose
    with pytest.raises(ValueError):
        write_motion(broken, target)
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- bad input


GOOD = (
    "squat\nversion=1\nnRows=3\nnColumns=4\ninDegrees=yes\nendheader\n"
    "time\tpelvis_tilt\tknee_angle_r\tknee_angle_l\n"
    "0.00\t1.0\t2.0\t3.0\n0.01\t1.0\t2.0\t3.0\n0.02\t1.0\t2.0\t3.0\n"
)


@pytest.mark.parametrize(
    "text, line, problem",
    [
        ("", 1, "empty"),
        ("   \n\n", 1, "empty"),
        (GOOD.replace("endheader\n", ""), None, "endheader"),
        (GOOD.replace("0.01\t1.0\t2.0", "0.01\t1.0\tabc"), 9, "'abc' is not a number"),
        (GOOD.replace("0.01\t1.0\t2.0", "0.01\t1.0\tnan"), 9, "not a finite number"),
        (GOOD.replace("0.01\t1.0\t2.0", "0.01\t1.0\tinf"), 9, "not a finite number"),
        (GOOD.replace("0.01\t1.0\t2.0\t3.0", "0.01\t1.0\t2.0"), 9, "3 fields, expected 4"),
        (GOOD[: GOOD.rindex("\t")], 10, "truncated"),
        (GOOD.replace("nRows=3", "nRows=5"), 3, "nrows=5 but the file has 3"),
        (GOOD.replace("nColumns=4", "nColumns=9"), 4, "ncolumns=9"),
        (GOOD.replace("nRows=3", "nRows=three"), 3, "not a whole number"),
        (GOOD.replace("inDegrees=yes", "inDegrees=maybe"), 5, "inDegrees must be"),
        (GOOD.replace("0.02\t", "0.005\t"), 10, "time does not increase"),
        (GOOD.replace("time\t", "frame\t"), 7, "expected 'time'"),
        (GOOD.split("time")[0], 6, "no column labels"),
        (GOOD.split("0.00")[0], 7, "no data rows"),
        ("a,b,c\n1,2,3\n", None, "not an OpenSim"),
    ],
    ids=["empty", "blank", "no-endheader", "non-numeric", "nan", "inf", "short-row", "truncated",
         "wrong-nrows", "wrong-ncolumns", "bad-nrows", "bad-indegrees", "time-backwards",
         "no-time", "no-labels", "no-rows", "csv"],
)
def test_bad_input_names_file_line_and_problem(
    tmp_path: Path, text: str, line: int | None, problem: str
) -> None:
    path = tmp_path / "bad.mot"
    path.write_text(text)
    with pytest.raises(MotionFileError) as caught:
        read_table(path)
    message = str(caught.value)
    assert message.startswith(str(path) + (f":{line}:" if line else ":")), message
    assert problem in message
    assert "\n" not in message


def test_not_a_motion_at_all(tmp_path: Path) -> None:
    path = tmp_path / "grf.mot"
    path.write_text(GOOD.replace("pelvis_tilt\tknee_angle_r\tknee_angle_l", "fx\tfy\tfz"))
    with pytest.raises(MotionFileError, match="not a motion of the Lai-Arnold model"):
        read_motion(path)
    with pytest.raises(MotionFileError, match="missing 30 coordinate"):
        read_motion(_write(tmp_path / "g.mot", GOOD))
    png = tmp_path / "image.mot"
    png.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR")
    with pytest.raises(MotionFileError, match="binary"):
        read_motion(png)
    with pytest.raises(MotionFileError, match="no such file"):
        read_motion(tmp_path / "absent.mot")


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path
