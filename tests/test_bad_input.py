"""Every bad input to run_scenario.py is refused the same way: exit code 2, one line on stderr that
names the field (or argument) and stays under 300 characters, no traceback, in well under 2 s, and
nothing written or created. Most cases call ``main()`` in this process (the import of Drake is paid
once); a few run the real command line as a subprocess."""
from __future__ import annotations

import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import pytest

from pmaf_drake.cli import main

REPO = Path(__file__).resolve().parents[1]
MAX_LINE = 300
MAX_SECONDS = 2.0


def _alias_bomb(levels: int, width: int) -> str:
    lines = [f"a0: &a0 [{', '.join(['lol'] * width)}]"]
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * width)}]")
    return "\n".join(lines) + "\n"


def _nested_blocks(depth: int) -> str:
    return "".join(f"{'  ' * i}k{i}:\n" for i in range(depth)) + f"{'  ' * depth}x\n"


SECTIONS = ("robot", "planner", "controller", "perception", "simulation")
# (case id, --scenario_text, the field the message must name)
TEXT_CASES = [
    *[(f"{s}-null", f"{{{s}: null}}", s) for s in SECTIONS],
    ("goal-null", "{goal: null}", "goal"),
    ("obstacles-null", "{obstacles: null}", "obstacles"),
    ("obstacle-item-null", "{obstacles: [null]}", "obstacles[0]"),
    ("scalar-null", "{duration: null}", "duration"),
    ("vector-item-null", "{goal: {position: [null, 0, 0.7]}}", "goal.position[0]"),
    ("seed-negative", "{seed: -1}", "seed"),
    ("marker-faces-unknown", "{perception: {marker_faces: every}}", "perception.marker_faces"),
    ("marker-faces-too-many-ids", "{perception: {source: camera, marker_faces: each_camera, "
     "cameras: [{}, {}, {}, {}, {}, {}]}}", "perception.marker_dictionary"),
    ("seed-too-large", "{seed: 4294967296}", "seed"),
    ("seed-fraction", "{seed: 1.5}", "seed"),
    ("seed-infinite", "{seed: .inf}", "seed"),
    ("n-agents-1e9", "{planner: {n_agents: 1000000000}}", "planner.n_agents"),
    ("n-agents-sci", "{planner: {n_agents: 1e9}}", "planner.n_agents"),
    ("n-agents-zero", "{planner: {n_agents: 0}}", "planner.n_agents"),
    ("max-pred-steps", "{planner: {max_pred_steps: 100000000}}", "planner.max_pred_steps"),
    ("heuristics-too-many", "{planner: {heuristics: [" + ", ".join(["random"] * 500) + "]}}", "planner.heuristics"),
    ("route-too-long", "{planner: {route: [" + ", ".join(["[0.0, 0.0, 0.9]"] * 12000) + "]}}", "planner.route"),
    ("list-too-long", "{planner: {initial_velocity: [" + ", ".join(["0.0"] * 100000) + "]}}", "planner.initial_velocity"),
    ("duration-huge", "{duration: 1e9}", "duration"),
    ("duration-negative", "{duration: -5}", "duration"),
    ("duration-nan", "{duration: .nan}", "duration"),
    ("duration-string", "{duration: soon}", "duration"),
    ("duration-bool", "{duration: true}", "duration"),
    ("time-step-tiny", "{simulation: {time_step: 1e-9}}", "simulation.time_step"),
    ("publish-period-tiny", "{simulation: {publish_period: 1e-9}}", "simulation.publish_period"),
    ("too-many-obstacles", "{obstacles: [" + ", ".join(["{center: [0.2, 0.25, 1.0], radii: [0.01, 0.01, 0.01]}"] * 101) + "]}",
     "obstacles"),
    ("image-huge", "{perception: {source: camera, image_width: 100000}}", "perception.image_width"),
    ("marker-id-outside-dictionary", "{perception: {source: camera}, obstacles: [{center: [0.2, 0.25, 1.0], marker_id: 50}]}",
     "obstacles[0].marker_id"),
    ("marker-index-outside-dictionary", "{perception: {source: camera}, obstacles: ["
     + ", ".join(f"{{center: [{0.5 - 0.02 * i:.2f}, 0.28, 1.05], radii: [0.005, 0.005, 0.005]}}" for i in range(51)) + "]}",
     "obstacles"),
    ("marker-id-negative", "{obstacles: [{center: [0.2, 0.25, 1.0], marker_id: -7}]}", "obstacles[0].marker_id"),
    ("marker-ids-twice", "{obstacles: [{center: [0.2, 0.25, 1.0], marker_id: 3}, {center: [0.3, 0.25, 1.0], marker_id: 3}]}",
     "obstacles"),
    ("goal-under-table", "{goal: {position: [0.5, 0.0, -0.13]}}", "goal.position"),
    ("goal-on-table", "{goal: {position: [0.5, 0.0, 0.08]}}", "goal.position"),
    ("goal-outside-workspace", "{goal: {position: [0.5, 0.5, 0.7]}}", "goal.position"),
    ("goal-out-of-reach", "{goal: {position: [2.5, 0.0, 0.7]}}", "goal.position"),
    ("goal-in-obstacle", "{obstacles: [{center: [0.5, 0.0, 0.7], radii: [0.1, 0.1, 0.1]}]}", "goal.position"),
    ("goal-two-numbers", "{goal: {position: [0.5, 0.0]}}", "goal.position"),
    ("goal-tolerance-zero", "{goal: {tolerance: 0}}", "goal.tolerance"),
    ("radii-negative", "{obstacles: [{center: [0.2, 0.25, 1.0], radii: [-0.1, 0.1, 0.1]}]}", "obstacles[0].radii"),
    ("start-in-obstacle", "{obstacles: [{center: [-0.757, 0.006, 0.618], radii: [0.1, 0.1, 0.1]}]}", "obstacles[0].center"),
    ("joint-outside-range", "{robot: {q_left: [9, 0, 0, -1, 0, 2, 0]}}", "robot.q_left[0]"),
    ("unknown-key", "{planner: {n_agnets: 3}}", "planner.n_agnets"),
    ("unknown-top-key", "{durration: 3}", "durration"),
    ("unknown-non-ascii-key", "{plänner: {}}", "plänner"),
    ("unknown-long-key", "{" + "k" * 20000 + ": 1}", "<yaml>"),  # YAML: a plain key has at most 1024 characters
    ("unknown-longish-key", "{" + "k" * 1000 + ": 1}", "kkkk"),
    ("wrong-type-list", "{obstacles: {center: 1}}", "obstacles"),
    ("wrong-type-mapping", "{planner: 3}", "planner"),
    ("wrong-type-string", "{name: [1, 2]}", "name"),
    ("wrong-type-bool", "{simulation: {wait_for_tray: 3}}", "simulation.wait_for_tray"),
    ("bad-enum", "{planner: {kind: rrt}}", "planner.kind"),
    ("bad-enum-contact", "{simulation: {contact_model: soft}}", "simulation.contact_model"),
    ("long-value-in-message", "{name: [" + ", ".join(["1"] * 5000) + "]}", "name"),
    ("duplicate-key", "duration: 3\nseed: 1\nduration: 4\n", "duration"),
    ("duplicate-nested-key", "{planner: {kind: cfp, kind: cf}}", "kind"),
    ("nested-brackets-20000", "[" * 20000 + "]" * 20000, "<yaml>"),
    ("nested-braces-20000", "{a: " * 20000 + "1" + "}" * 20000, "<yaml>"),
    ("nested-blocks-200", _nested_blocks(200), "<yaml>"),
    ("alias-bomb-9x9", _alias_bomb(9, 9), "<yaml>"),
    ("alias-bomb-8x8", _alias_bomb(8, 8), "<yaml>"),
    ("many-aliases", "a: &a 1\nb: [" + ", ".join(["*a"] * 1500) + "]\n", "<yaml>"),
    ("text-10-mb", "name: x\n" + "#" * (10 << 20) + "\n", "<yaml>"),
    ("syntax-error", "{planner: [}", "<yaml>"),
    ("tab-indent", "planner:\n\tkind: cf\n", "<yaml>"),
    ("python-tag", "{name: !!python/object/apply:os.system [ls]}", "<yaml>"),
    ("top-level-list", "[1, 2, 3]", "<root>"),
    ("top-level-scalar", "hello", "<root>"),
    ("undefined-alias", "{name: *nothing}", "<yaml>"),
    ("non-string-key", "{1: 2}", "1"),
    ("route-point-in-obstacle", "{planner: {route: [[0.125, 0.0, 0.7]]}}", "planner.route[0]"),
    ("waypoints-without-route", "{planner: {route_mode: waypoints}}", "planner.route_mode"),
]


def _refused(capsys, argv, field, out_dir: Path):
    # The cases are written against dual_arm_static_1 (its goal (0.5, 0, 0.7) and obstacles, no
    # landing), not whatever the default scene is.
    if "--scenario_name" not in argv and "--scenario_file" not in argv:
        argv = ["--scenario_name", "dual_arm_static_1"] + list(argv)
    t0 = time.perf_counter()
    rc = main(argv + ["--no-meshcat", "--output", str(out_dir)])
    elapsed = time.perf_counter() - t0
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert rc == 2, (rc, captured.err[-500:])
    assert len(lines) == 1, captured.err[:1000]
    line = lines[0]
    assert len(line) < MAX_LINE, line
    assert "Traceback" not in captured.err and "Traceback" not in captured.out
    assert field in line, line
    assert elapsed < MAX_SECONDS, f"{elapsed:.2f} s: {line}"
    assert not out_dir.exists(), "a refused run must not create its output folder"
    return line


@pytest.mark.parametrize("case,text,field", TEXT_CASES, ids=[c[0] for c in TEXT_CASES])
def test_bad_scenario_text_is_refused_in_one_line(capsys, tmp_path, case, text, field):
    _refused(capsys, ["--scenario_text", text], field, tmp_path / "out")


def _file(tmp_path, name, content) -> Path:
    f = tmp_path / name
    if isinstance(content, bytes):
        f.write_bytes(content)
    else:
        f.write_text(content)
    return f


FILE_CASES = [
    ("directory", lambda d: (d / "adir").mkdir() or d / "adir", "--scenario_file"),
    ("missing", lambda d: d / "nope.yaml", "--scenario_file"),
    ("binary", lambda d: _file(d, "b.yaml", bytes(range(256)) * 8), "--scenario_file"),
    ("not-utf8", lambda d: _file(d, "l1.yaml", "name: caf\xe9\n".encode("latin-1")), "--scenario_file"),
    ("empty", lambda d: _file(d, "e.yaml", ""), "--scenario_file"),
    ("whitespace-only", lambda d: _file(d, "w.yaml", "  \n\n  \n"), "--scenario_file"),
    ("comment-only", lambda d: _file(d, "c.yaml", "# nothing here\n"), "goal"),
    ("ten-mb", lambda d: _file(d, "big.yaml", "name: x\n" + "# padding\n" * (1 << 20)), "--scenario_file"),
    ("alias-bomb", lambda d: _file(d, "bomb.yaml", _alias_bomb(9, 9)), "<yaml>"),
    ("no-goal", lambda d: _file(d, "g.yaml", "obstacles: []\n"), "goal"),
]


@pytest.mark.parametrize("case,make,field", FILE_CASES, ids=[c[0] for c in FILE_CASES])
def test_bad_scenario_file_is_refused_in_one_line(capsys, tmp_path, case, make, field):
    _refused(capsys, ["--scenario_file", str(make(tmp_path))], field, tmp_path / "out")


def test_bad_output_and_graphviz_are_refused_before_anything_is_built(capsys, tmp_path):
    a_file = _file(tmp_path, "plain.txt", "x")
    # --output is a file / lies under a file
    for out, field in ((a_file, "--output"), (a_file / "sub", "--output"), (a_file / "a" / "b", "--output")):
        t0 = time.perf_counter()
        assert main(["--no-meshcat", "--output", str(out)]) == 2
        line = capsys.readouterr().err.strip()
        assert "\n" not in line and field in line and len(line) < MAX_LINE and time.perf_counter() - t0 < MAX_SECONDS
    assert a_file.read_text() == "x"
    # a folder of someone else's files is not taken over
    mine = tmp_path / "pictures"
    mine.mkdir()
    (mine / "holiday.jpg").write_text("j")
    (mine / "path.png").write_text("p")
    assert main(["--no-meshcat", "--output", str(mine)]) == 2
    line = capsys.readouterr().err.strip()
    assert "--output" in line and "no run wrote" in line
    assert sorted(p.name for p in mine.iterdir()) == ["holiday.jpg", "path.png"]
    # --graphviz into a missing folder, onto a folder, or in point-mass mode (no diagram)
    for argv in (["--graphviz", str(tmp_path / "missing" / "d.dot")], ["--graphviz", str(tmp_path)],
                 ["--graphviz", str(tmp_path / "d.dot"), "--mode", "point_mass"]):
        _refused(capsys, argv, "--graphviz", tmp_path / "out")


MODE_CASES = [
    ("landing-point-mass", ["--scenario_name", "dual_arm_landing", "--mode", "point_mass"], "landing"),
    ("landing-kinematic", ["--scenario_name", "dual_arm_landing", "--mode", "kinematic"], "landing"),
    ("none-kinematic", ["--scenario_text", "{planner: {kind: none}}", "--mode", "kinematic"], "planner.kind"),
    ("none-point-mass", ["--scenario_text", "{planner: {kind: none}}", "--mode", "point_mass"], "planner.kind"),
    ("bad-mode", ["--mode", "dynamic"], "--mode"),
    ("unknown-scene", ["--scenario_name", "dual_arm_nowhere"], "--scenario_name"),
    ("unknown-option-set", ["--options", "seven_options"], "--options"),
    ("unknown-option-set-in-a-list", ["--options", "reach_aware,six_options"], "--options"),
    ("name-and-file", ["--scenario_name", "dual_arm_trap", "--scenario_file", "x.yaml"], "--scenario_file"),
    ("unknown-argument", ["--fast"], "--fast"),
    ("argument-without-value", ["--scenario_text"], "--scenario_text"),
]


@pytest.mark.parametrize("case,argv,field", MODE_CASES, ids=[c[0] for c in MODE_CASES])
def test_bad_mode_and_arguments_are_refused_in_one_line(capsys, tmp_path, case, argv, field):
    _refused(capsys, argv, field, tmp_path / "out")


def test_the_size_checks_do_not_allocate_what_the_input_asks_for():
    """n_agents 10^9 is refused by its bound, not after building a list of 10^9 agents."""
    from pmaf_drake.errors import ScenarioError
    from pmaf_drake.scenario import load_scenario

    tracemalloc.start()
    with pytest.raises(ScenarioError, match="n_agents"):
        load_scenario(text="{planner: {n_agents: 1000000000}}")
    with pytest.raises(ScenarioError, match="expands to more than"):
        load_scenario(text=_alias_bomb(9, 9))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 50e6, f"{peak / 1e6:.0f} MB"


def test_scientific_notation_is_a_number_wherever_a_number_is():
    from pmaf_drake.scenario import load_scenario

    s = load_scenario(text="{duration: 1e2, seed: 1e1, goal: {tolerance: 1e-2}, planner: {n_agents: 1E1, "
                           "v_max: 2.0e-1, max_pred_steps: 1.5e3}, obstacles: [{center: [1.25e-1, 0, 1E0]}]}")
    assert s.duration == 100.0 and s.goal.tolerance == 0.01 and s.planner.v_max == 0.2
    assert s.seed == 10 and s.planner.n_agents == 10 and s.planner.max_pred_steps == 1500
    assert type(s.seed) is int and type(s.planner.n_agents) is int
    assert s.obstacles[0].center == [0.125, 0.0, 1.0]
    # strings stay strings: a name that looks like a number only when quoted
    assert load_scenario(text="{name: '1e3'}").name == "1e3"


def test_yaml_that_is_fine_stays_fine():
    """Anchors and aliases of a modest size, and keys given once, are read as before."""
    from pmaf_drake.scenario import load_scenario

    s = load_scenario(text="{goal: {position: &g [0.5, 0.0, 0.7]}, planner: {route: [*g]}}")
    assert s.planner.route == [[0.5, 0.0, 0.7]]


SUBPROCESS_CASES = [
    (["--scenario_text", "{planner: null}"], "planner"),
    (["--scenario_text", "[" * 20000 + "]" * 20000], "<yaml>"),
    (["--scenario_file", "ALIAS_BOMB"], "<yaml>"),
    (["--scenario_file", "DIRECTORY"], "--scenario_file"),
    (["--output", "A_FILE"], "--output"),
]


@pytest.mark.parametrize("argv,field", SUBPROCESS_CASES, ids=["null-section", "brackets", "alias-bomb", "dir", "output-file"])
def test_the_command_line_refuses_in_one_line(tmp_path, argv, field):
    subst = {"ALIAS_BOMB": str(_file(tmp_path, "bomb.yaml", _alias_bomb(9, 9))),
             "DIRECTORY": str(tmp_path), "A_FILE": str(_file(tmp_path, "f.txt", "x"))}
    argv = [subst.get(a, a) for a in argv]
    out = tmp_path / "out"
    extra = [] if "--output" in argv else ["--output", str(out)]
    r = subprocess.run([sys.executable, str(REPO / "run_scenario.py"), "--no-meshcat", *argv, *extra],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr[-500:]
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and len(lines[0]) < MAX_LINE and field in lines[0], r.stderr[:500]
    assert "Traceback" not in r.stderr and r.stdout == ""
    assert not out.exists()
