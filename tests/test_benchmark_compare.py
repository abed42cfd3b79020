"""The behaviour check's comparison of two results.csv: the clock's columns ignored, anything else
reported."""
from pmaf_drake.benchmark.compare import compare, is_clock_column, main

HEADER = "task,scene,scene_set,planner,mode,success,path_length_m,task_wall_s,timing.wall_time_s,timing.sim_time_s,timing.planner_cycle_us.n\n"


def _write(path, rows):
    path.write_text(HEADER + "".join(rows))
    return path


def test_equal_runs_at_other_speeds_agree(tmp_path):
    a = _write(tmp_path / "a.csv", ["0,s1,gen,cfp,full,True,1.5,10.0,9.0,12.0,1200\n"])
    b = _write(tmp_path / "b.csv", ["0,s1,gen,cfp,full,True,1.5,30.0,27.0,12.0,1200\n"])
    diffs, summary = compare(a, b)
    assert diffs == [] and summary["rows"] == 1
    assert main([str(a), str(b)]) == 0


def test_a_changed_result_a_changed_simulated_time_and_a_missing_row_are_reported(tmp_path):
    a = _write(tmp_path / "a.csv", ["0,s1,gen,cfp,full,True,1.5,10.0,9.0,12.0,1200\n",
                                    "1,s2,gen,cfp,full,True,1.7,10.0,9.0,12.0,1200\n"])
    b = _write(tmp_path / "b.csv", ["0,s1,gen,cfp,full,False,1.5,10.0,9.0,12.5,1200\n"])
    diffs, _ = compare(a, b)
    assert "s1/gen/cfp/full: success: 'True' -> 'False'" in diffs[0]
    assert any("timing.sim_time_s" in d for d in diffs)
    assert any(d.startswith("s2/gen/cfp/full: only in") for d in diffs)
    assert len(diffs) == 3
    assert main([str(a), str(b)]) == 1


def test_which_columns_are_the_clocks():
    assert is_clock_column("task_wall_s") and is_clock_column("timing.real_time_factor")
    assert is_clock_column("timing.controller_step_us.median")
    assert not is_clock_column("timing.sim_time_s") and not is_clock_column("timing.planner_cycle_us.n")
    assert not is_clock_column("path_length_m")


def test_not_a_results_file_is_bad_input(tmp_path, capsys):
    bad = tmp_path / "x.csv"
    bad.write_text("a,b\n1,2\n")
    assert main([str(bad), str(bad)]) == 2
    assert "not a batch's results.csv" in capsys.readouterr().err


def test_common_rows_only_and_ignored_columns(tmp_path):
    a = _write(tmp_path / "a.csv", ["0,s1,gen,cfp,full,True,1.5,10.0,9.0,12.0,1200\n",
                                    "1,s2,gen,cfp,full,True,1.7,10.0,9.0,12.0,1200\n"])
    b = _write(tmp_path / "b.csv", ["5,s1,gen,cfp,full,True,1.5,10.0,9.0,12.0,1200\n"])
    diffs, summary = compare(a, b, common=True, ignore=("task",))
    assert diffs == [] and summary["rows"] == 1 and summary["rows_left_out"] == 1
    assert compare(a, b, common=True)[0] == ["s1/gen/cfp/full: task: '0' -> '5'"]  # task compared unless ignored
    c = _write(tmp_path / "c.csv", ["5,s1,gen,cfp,full,True,1.6,10.0,9.0,12.0,1200\n"])
    assert compare(a, c, common=True, ignore=("task",))[0] == ["s1/gen/cfp/full: path_length_m: '1.5' -> '1.6'"]
    assert main([str(a), str(b), "--common", "--ignore", "task"]) == 0
