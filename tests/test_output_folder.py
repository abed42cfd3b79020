"""A run owns its output folder: it replaces every file an earlier run wrote there, leaves alone
what no run wrote, writes nothing when refused, and records an internal error in metrics.json.
The runs here are faked (the runner replaced by a function that writes a few files) except one
real point-mass pair."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import pmaf_drake.runner as runner
from pmaf_drake import metrics as M
from pmaf_drake.cli import main
from pmaf_drake.output import MANIFEST

REPO = Path(__file__).resolve().parents[1]


def _fake_run(pngs):
    def run(scenario, mode="full", meshcat=None, output_dir=None, graphviz_file=None, plots=True, progress=None):
        if plots:
            for name in pngs:
                (Path(output_dir) / name).write_bytes(b"png")
        m = M.empty_metrics(scenario, mode)
        m["success"] = True
        return runner.RunResult(metrics=m)
    return run


def _files(folder: Path):
    return sorted(p.name for p in folder.iterdir())


def test_a_run_replaces_every_file_of_the_run_before(monkeypatch, tmp_path, capsys):
    out = tmp_path / "out"
    monkeypatch.setattr(runner, "run", _fake_run(["path.png", "landing.png"]))
    assert main(["--no-meshcat", "--output", str(out)]) == 0
    assert _files(out) == [MANIFEST, "landing.png", "metrics.json", "path.png"]
    assert json.loads((out / MANIFEST).read_text())["files"] == ["landing.png", "metrics.json", "path.png"]
    # the summary names the files it wrote
    assert "landing.png, metrics.json, path.png" in capsys.readouterr().out
    # a --no-plots run leaves none of the earlier PNGs beside its metrics
    assert main(["--no-meshcat", "--no-plots", "--output", str(out)]) == 0
    assert _files(out) == [MANIFEST, "metrics.json"]
    # a file the user put there is no run's: it stays, and is not listed as the run's
    (out / "notes.txt").write_text("mine")
    monkeypatch.setattr(runner, "run", _fake_run(["path.png"]))
    assert main(["--no-meshcat", "--output", str(out)]) == 0
    assert _files(out) == [MANIFEST, "metrics.json", "notes.txt", "path.png"]
    assert json.loads((out / MANIFEST).read_text())["files"] == ["metrics.json", "path.png"]


def test_an_output_folder_of_an_older_version_is_taken_over(monkeypatch, tmp_path):
    """No manifest, but only what runs write (metrics.json, replay.html, PNGs): an older run's."""
    out = tmp_path / "output"
    out.mkdir()
    for name in ("metrics.json", "replay.html", "task_priorities.png"):
        (out / name).write_text("old")
    monkeypatch.setattr(runner, "run", _fake_run([]))
    assert main(["--no-meshcat", "--output", str(out)]) == 0
    assert _files(out) == [MANIFEST, "metrics.json"]
    assert json.loads((out / "metrics.json").read_text())["success"] is True


def test_a_refused_run_writes_nothing_and_keeps_the_run_before(monkeypatch, tmp_path, capsys):
    out = tmp_path / "out"
    monkeypatch.setattr(runner, "run", _fake_run(["path.png"]))
    assert main(["--no-meshcat", "--output", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert main(["--no-meshcat", "--output", str(out), "--scenario_text", "{seed: -1}"]) == 2
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    fresh = tmp_path / "never"
    assert main(["--no-meshcat", "--output", str(fresh), "--scenario_text", "{planner: null}"]) == 2
    assert not fresh.exists()


@pytest.mark.parametrize("error", [RuntimeError("the plant diverged"), KeyboardInterrupt()])
def test_a_failed_run_writes_metrics_json_with_the_failure(monkeypatch, tmp_path, capsys, error):
    out = tmp_path / "out"
    monkeypatch.setattr(runner, "run", _fake_run(["path.png", "clearance.png"]))
    assert main(["--no-meshcat", "--output", str(out)]) == 0

    def failing(*args, **kwargs):
        raise error
    monkeypatch.setattr(runner, "run", failing)
    assert main(["--no-meshcat", "--output", str(out)]) == 1
    err = capsys.readouterr().err
    m = json.loads((out / "metrics.json").read_text())
    assert m["success"] is False and m["scenario"] == "dual_arm_pick_and_place"
    if isinstance(error, RuntimeError):
        assert m["failure_reason"] == "internal error: RuntimeError: the plant diverged"
        assert "Traceback" in err and "metrics.json" in err        # the traceback is for a bug report
    else:
        assert m["failure_reason"] == "interrupted"
    assert set(m) >= set(M.METRIC_KEYS)                            # every key, null where not computed
    assert _files(out) == [MANIFEST, "metrics.json"]               # nothing of the run before is left


def test_a_real_run_pair_in_point_mass_mode(tmp_path):
    """The real command line: plots, then --no-plots into the same folder; --json keeps the line."""
    out = tmp_path / "out"
    cmd = [sys.executable, str(REPO / "run_scenario.py"), "--no-meshcat", "--mode", "point_mass",
           "--scenario_name", "dual_arm_trap", "--output", str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert _files(out) == [MANIFEST, "agent_costs.png", "metrics.json", "planner_path.png"]
    assert "success (the whole task); paper criterion: success" in r.stdout and "planner_path.png" in r.stdout
    assert "\r" not in r.stdout                                    # no progress line off a terminal
    r = subprocess.run(cmd + ["--no-plots", "--json"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert _files(out) == [MANIFEST, "metrics.json"]
    line = json.loads(r.stdout)                                     # stdout is the one JSON line
    assert line["success"] is True and line["scenario"] == "dual_arm_trap"
