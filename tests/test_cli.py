"""The bige command: examples in every help page, one-line errors with exit code 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import click
import pytest
from click.testing import CliRunner
from conftest import data_path

from bige.runtime import read_motion
from bige.runtime.cli import main


def _commands(group: click.Group, prefix: tuple[str, ...] = ()):
    for name, command in group.commands.items():
        yield prefix + (name,), command
        if isinstance(command, click.Group):
            yield from _commands(command, prefix + (name,))


def test_every_subcommand_help_shows_an_example() -> None:
    runner = CliRunner()
    for path, _command in _commands(main):
        result = runner.invoke(main, [*path, "--help"])
        assert result.exit_code == 0, path
        assert "bige " in result.output and "Example" in result.output, path


def test_segment_writes_reps_and_json(tmp_path: Path) -> None:
    trial = data_path("trials/addbiomechanics_expert1/squats1.mot")
    result = CliRunner().invoke(main, ["segment", str(trial), "--out", str(tmp_path), "--json"])
    assert result.exit_code == 0, result.output
    reps = json.loads(result.output)["reps"]
    assert len(reps) == 5
    for rep in reps:
        motion = read_motion(rep["file"])
        assert motion.time[0] == pytest.approx(rep["start"], abs=0.011)
        assert motion.time[-1] == pytest.approx(rep["end"], abs=0.011)
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"squats1_rep{i}.mot" for i in range(1, 6)]


def test_bad_input_is_one_line_exit_2_no_traceback(tmp_path: Path) -> None:
    bad = tmp_path / "bad.mot"
    bad.write_text("squat\nnRows=3\nendheader\ntime\tknee_angle_r\n0\t1\n0.01\tx\n")
    run = subprocess.run([sys.executable, "-m", "bige.runtime.cli", "segment", str(bad), "--out",
                          str(tmp_path / "out")], capture_output=True, text=True)
    assert run.returncode == 2
    assert run.stderr.strip().count("\n") == 0 and "Traceback" not in run.stderr
    assert f"{bad}:6:" in run.stderr and "'x' is not a number" in run.stderr
    assert not (tmp_path / "out").exists(), "nothing written for a bad input"


def test_unknown_holdout_is_a_clear_error(tmp_path: Path) -> None:
    source = data_path("trials/opencap-processing_squat")
    result = CliRunner().invoke(main, ["train", "dataset", str(source), "--out", str(tmp_path),
                                       "--holdout", "nobody"])
    assert result.exit_code == 2 and "no such subject" in result.output
