"""Report: Table III/IV aggregation against hand-worked numbers, the paper's values beside ours,
cost-log extraction, the Fig. 11 smoothing, and the plots."""
import math

import numpy as np
import pytest

from pmaf_drake.benchmark import report as R


def _row(scene, planner, success, path=None, track=None, switches=None, collision=None, cp=0.1, status="ok",
         scene_set="dynamic", mode="full", reached=True, reason=None, task=None):
    """``success``: the paper's criterion (``paper_success``, what the paper's tables count);
    ``task``: task success (``success``)."""
    return {"scene": scene, "scene_set": scene_set, "planner": planner, "mode": mode, "status": status,
            "paper_success": success, "success": task, "path_length_m": path, "tracking_error_mm.mean": track, "agent_switches": switches,
            "collision": collision, "control_point_clearance_m": cp, "reached_goal": reached,
            "joint_limit_violation": False, "failure_reason": reason}


ROWS = [
    _row("s0", "cfp", True, 1.3, 2.0, 0, False),
    _row("s1", "cfp", True, 1.5, 4.0, 2, True),
    _row("s2", "cfp", False, 2.9, None, 5, False, cp=-0.01, reason="control sphere entered an obstacle"),
    _row("s0", "apf", False, None, None, 0, None, reached=False, reason="timeout"),
    _row("s1", "apf", False, status="timeout", reason="timeout: exceeded"),
    _row("s2", "apf", True, 2.0, 11.0, 0, None),
]


def test_summary_matches_hand_computation():
    s = R.summarize(ROWS)
    cfp = s[("full", "cfp")]
    assert cfp["runs"] == 3 and cfp["successes"] == 2
    assert cfp["success_rate"] == pytest.approx(200 / 3)
    # mean ± population std over the two successes only: (1.3, 1.5) -> 1.4 ± 0.1
    assert cfp["path"][0] == pytest.approx(1.4) and cfp["path"][1] == pytest.approx(0.1)
    assert cfp["track"][:2] == pytest.approx((3.0, 1.0))
    assert cfp["switches"][:2] == pytest.approx((1.0, 1.0))
    assert cfp["collision_rate"] == pytest.approx(100 / 3)
    assert cfp["control_sphere_hits"] == 1
    apf = s[("full", "apf")]
    assert apf["success_rate"] == pytest.approx(100 / 3)
    assert apf["path"][:2] == pytest.approx((2.0, 0.0))  # a single success: std 0, as the paper's APF
    assert apf["collision_rate"] is None
    assert apf["not_reached"] == 1 and apf["task_failures"] == 1


def test_table_iii_has_ours_and_paper():
    t = R.table_iii(ROWS)
    lines = [l for l in t.splitlines() if l.startswith("| full")]
    assert lines[0].startswith("| full | CFP | 3 | 66.67 (96.67) | 66.67 | – | 1.40 ± 0.10 (1.39 ± 0.07) "
                               "| 3.0 ± 1.0 (2.7 ± 1.2)")
    assert "1.00 ± 1.00 (0.57 ± 0.60)" in lines[0] and "| 33.3 | 1 |" in lines[0]
    assert lines[1].startswith("| full | APF | 3 | 33.33 (3.33) | 33.33 | – | 2.00 ± 0.00 (1.99 ± 0.00)")
    # Point-mass mode: `collision` is the control sphere's, not a whole-body one.
    pm = [dict(r, mode="point_mass") for r in ROWS]
    assert R.summarize(pm)[("point_mass", "cfp")]["collision_rate"] is None
    line = [l for l in R.table_iii(pm).splitlines() if l.startswith("| point_mass | CFP")][0]
    assert "n/a (point mass) | 1 | 0 | 0 | 0 | 0 |" in line


def test_table_iv_per_scene():
    rows = [dict(_row("dual_arm_static_1", "cfp", True, 1.41, 1.5, 1, False, scene_set="static", mode="full"),
                 tray_at_goal=True, left_workspace=False, workspace_violation_m=0.0),
            _row("dual_arm_static_1", "apf", False, scene_set="static", mode="full", reason="timeout"),
            dict(_row("dual_arm_trap", "mfi", True, 2.5, 0.7, 0, False, scene_set="static", mode="full"),
                 tray_at_goal=False, left_workspace=True, workspace_violation_m=0.1592),
            dict(_row("dual_arm_trap", "cfp", True, 1.5, None, 2, scene_set="static", mode="point_mass"),
                 left_workspace=False, workspace_violation_m=0.0005)]
    t = R.table_iv(rows)
    assert "| Dual Arm Static 1 | full | CFP | Yes (Yes) | Yes | Yes | 1.41 (1.37) | 1.5 (1.9) | 1 (1) |" in t
    assert "| Dual Arm Static 1 | full | APF | No (No) | – | – | – (–) | – (–) | – (–) | timeout |" in t
    # a success outside the workspace limits says by how much; the tray short of the goal says so
    assert "| Dual Arm Static 3 (trap) | full | MFI | Yes (Yes) | No (0.16 m out) | No | 2.50 (2.35) | 0.7 (0.9) " \
           "| – (–) |" in t
    # within the 1 mm tolerance counts as inside; point-mass mode has no tray
    assert "| Dual Arm Static 3 (trap) | point_mass | CFP | Yes (Yes) | Yes | – | 1.50 (1.51) |" in t
    assert "No static scenes" in R.table_iv(ROWS)


def test_extract_agent_costs_layouts():
    t = np.arange(5) * 0.01
    c = np.arange(15.0).reshape(5, 3)
    # point-mass layout (run_point_mass's "trajectories")
    got = R.extract_agent_costs({"success": True, "trajectories": {"t": t, "agent_costs": c,
                                                                   "best_agent": np.array([0, 0, 2, 2, 2.0])}})
    np.testing.assert_array_equal(got[1], c)
    np.testing.assert_array_equal(got[2], [0, 0, 2, 2, 2])
    # full-mode logger layout
    got = R.extract_agent_costs({"agent_costs": (t, c), "best_agent": (t, np.array([[0], [0], [1], [1], [2]]))})
    np.testing.assert_array_equal(got[0], t)
    np.testing.assert_array_equal(got[1], c)
    np.testing.assert_array_equal(got[2], [0, 0, 1, 1, 2])
    # dict of arrays
    got = R.extract_agent_costs({"time": t, "costs": c})
    np.testing.assert_array_equal(got[0], t)
    np.testing.assert_array_equal(got[1], c)
    assert got[2] is None
    assert R.extract_agent_costs({"x": 1}) is None
    assert R.extract_agent_costs(None) is None


def test_smoothing_is_a_gaussian_moving_average():
    rng = np.random.default_rng(0)
    y = rng.random((40, 2))
    s = R._smooth(y, 10)
    # Interior point against the direct weighted sum (sigma = window / 5, window of 10 samples).
    k = np.arange(10) - 4.5
    w = np.exp(-0.5 * (k / 2.0) ** 2)
    i = 20
    idx = i + np.arange(10) - 5  # np.convolve 'same' centring for an even window
    direct = np.sum(w[::-1] * y[idx, 0]) / w.sum()
    assert s[i, 0] == pytest.approx(direct)
    # A constant stays constant, including at the edges (normalised weights).
    np.testing.assert_allclose(R._smooth(np.full((30, 1), 3.0), 10), 3.0)


def test_plots_and_report(tmp_path):
    (tmp_path / "logs").mkdir()
    rng = np.random.default_rng(1)
    np.savez_compressed(tmp_path / "logs" / "s0__cfp__agent_costs.npz", t=np.arange(100) * 0.01,
                        costs=rng.random((100, 10)) * 100, best=np.repeat([0, 3, 3, 5], 25))
    rows = ROWS + [_row("dual_arm_static_2", "cfp", True, 1.7, None, 0, None, scene_set="static")]
    path = R.write_report(rows, tmp_path, command="python -m pmaf_drake.benchmark run ...", wall_s=12.0)
    text = path.read_text()
    assert "## Table III" in text and "## Table IV" in text and "Dual Arm Static 2" in text
    assert "control sphere entered an obstacle" in text
    for png in ("success_rate.png", "agent_costs_s0_cfp.png"):
        data = (tmp_path / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
        assert f"({png})" in text


def test_success_vs_time_limit():
    rows = [dict(_row("a", "apf", True), time_to_goal_s=12.0), dict(_row("b", "apf", True), time_to_goal_s=25.0),
            dict(_row("c", "apf", False), time_to_goal_s=None), dict(_row("d", "apf", True), time_to_goal_s=9.0)]
    line = [l for l in R.success_vs_time_limit(rows, (10, 20, 30)).splitlines() if "APF" in l][0]
    assert line == "| full | APF | 25.0 | 50.0 | 75.0 |"


def test_workspace_failures_counted():
    rows = [_row("a", "mfi", False, reason="workspace"), _row("b", "mfi", False, reason="timeout"),
            dict(_row("c", "mfi", False), workspace_violation_m=0.02), _row("d", "mfi", True)]
    s = R.summarize(rows)[("full", "mfi")]
    assert s["workspace"] == 2
    # Successes that also stayed inside the workspace limits: only d.
    assert s["success_rate_within_workspace"] == pytest.approx(25.0)
    rows.append(dict(_row("e", "mfi", True), left_workspace=True))
    s = R.summarize(rows)[("full", "mfi")]
    assert s["successes"] == 2 and s["success_rate_within_workspace"] == pytest.approx(20.0)


def test_contact_parts_split_carried_body_from_arms():
    rows = [
        dict(_row("s0", "cfp", True, 1.3, 2.0, 0, True), **{"min_clearance_body": "cup/cup",
                                                           "contacts.cup/cup": -0.02, "contacts.tray/tray": -0.01}),
        dict(_row("s1", "cfp", True, 1.3, 2.0, 0, True), **{"min_clearance_body": "left_panda/panda_link5",
                                                           "contacts.left_panda/panda_link5": -0.1,
                                                           "contacts.tray/tray": -0.001}),
        dict(_row("s2", "cfp", True, 1.3, 2.0, 0, False), **{"min_clearance_body": "tray/tray"}),
        dict(_row("s3", "cfp", True, 1.3, 2.0, 0, False), **{"min_clearance_body": "tray/tray",
                                                            "contacts.tray/tray": ""}),  # csv blank
    ]
    v = R.summarize(rows)[("full", "cfp")]
    assert v["carried_contact_rate"] == pytest.approx(50.0)  # s0, s1 of four
    assert v["arm_contact_rate"] == pytest.approx(25.0)  # s1
    line = [l for l in R.table_iii(rows).splitlines() if l.startswith("| full | CFP")][0]
    assert "| 50.0 (tray/cup 50, arms 25) |" in line
    # rows from before the metric: no split, table as before
    assert R.summarize(ROWS)[("full", "cfp")]["carried_contact_rate"] is None


def test_success_with_the_tray_at_the_goal_counts_only_successes_whose_tray_arrived():
    rows = [dict(r, tray_at_goal=at) for r, at in zip(ROWS[:3], (True, False, True))]  # s2 is a failure
    v = R.summarize(rows)[("full", "cfp")]
    assert v["success_rate_tray_at_goal"] == pytest.approx(100 / 3)  # only s0
    line = [l for l in R.table_iii(rows).splitlines() if l.startswith("| full | CFP")][0]
    assert "| 66.67 (96.67) | 66.67 | 33.33 | 1.40" in line


def test_carried_table_counts_by_hand():
    # CFP: s0 success, tray at goal, nothing touched; s1 success but tray short and a contact;
    # s2 failed (control sphere hit, cup lost). APF: s0 timeout, s1 crashed, s2 success, tray at goal.
    tray = {("s0", "cfp"): True, ("s1", "cfp"): False, ("s2", "cfp"): False,
            ("s0", "apf"): False, ("s1", "apf"): None, ("s2", "apf"): True}
    cup = {("s2", "cfp"): False, ("s0", "apf"): True}
    rows = [dict(r, tray_at_goal=tray[(r["scene"], r["planner"])], cup_on_tray=cup.get((r["scene"], r["planner"]), True))
            for r in ROWS]
    rows[5]["collision"] = False
    t = R.table_carried(rows)
    cfp = [l for l in t.splitlines() if l.startswith("| full | CFP")][0]
    # tray at goal 1/3; reached with the sphere clear: s0, s1 (s2 has cp < 0) = 2/3; contact-free
    # success: s0 only; cup lost: s2; successes short of the goal: s1
    assert cfp == "| full | CFP | 3 | 33 | 67 | 33 | 1 | 1 |"
    apf = [l for l in t.splitlines() if l.startswith("| full | APF")][0]
    # s0 not reached, s1 crashed: only s2 counts, at the goal and contact-free
    assert apf == "| full | APF | 3 | 33 | 33 | 33 | 0 | 0 |"
    assert "No full-mode or kinematic-mode runs" in R.table_carried([dict(r, mode="point_mass") for r in ROWS])
    # kinematic mode carries the cup rigidly: the same counts, no cup column
    kin = R.table_carried([dict(r, mode="kinematic", cup_on_tray=None) for r in rows])
    assert [l for l in kin.splitlines() if l.startswith("| kinematic | CFP")][0] == "| kinematic | CFP | 3 | 33 | 67 | 33 | – | 1 |"


def test_table_per_scene_counts_exclusive_solutions():
    def row(scene, planner, success, tray=True, mode="full"):
        return dict(_row(scene, planner, success, mode=mode), tray_at_goal=tray)
    rows = [row("a", "cfp", True), row("a", "cf", False),                # CFP alone
            row("b", "cfp", True, tray=False), row("b", "cf", True),     # CF alone: CFP's tray short
            row("c", "cfp", True), row("c", "cf", True),                 # both
            row("d", "cfp", False), row("d", "cf", False),               # neither
            row("e", "cfp", True)]                                       # CF did not run it: left out
    t = R.table_per_scene(rows)
    assert "| full | CFP | 4 | 2 | 1 | 1 |" in t
    assert "| full | CF | 4 | 2 | 1 | 1 |" in t
    # point mass: success alone decides (no tray)
    pm = [row("a", "cfp", True, tray=False, mode="point_mass"), row("a", "cf", False, mode="point_mass")]
    assert "| point_mass | CFP | 1 | 1 | 1 | 0 |" in R.table_per_scene(pm)
    assert "at least two planners" in R.table_per_scene([row("a", "cfp", True)])
