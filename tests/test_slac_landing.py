"""End-to-end on the SLAC test harness (dual-Panda scene + WrenchEstimator + Slac + a small
kinematic controller): internal squeeze does not look like contact; landings on tilted surfaces."""
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from pmaf_drake.slac import landing as L
from pmaf_drake.slac.config import LandingConfig
from pmaf_drake.sim.landing_harness import HarnessController, build_landing_harness, run_landing_harness
from pmaf_drake.sim.landing_study import study_config
from pmaf_drake.slac.wrench import contact_detected


def test_internal_squeeze_does_not_trigger_contact():
    """Paper §VII-A: squeezing the tray (hands commanded 7 mm closer than the welds allow) loads
    each hand beyond the element-wise threshold, while the combined wrench of Eq. (50) barely
    moves: it stays under half of each threshold. Means over 0.2 s (the closed arm-tray-arm chain
    makes the joint-torque estimate chatter from step to step, which SLAC low-passes)."""
    h = build_landing_harness(LandingConfig())  # the landing never starts: far from its spot
    sim = Simulator(h.diagram)
    root = sim.get_mutable_context()
    sim.AdvanceTo(0.4)
    cc = h.controller.GetMyMutableContextFromRoot(root)
    x = cc.get_discrete_state(0).value().copy()
    p = x[HarnessController._PLR0]
    x[HarnessController._PLR0] = p * (1.0 - 0.007 / np.linalg.norm(p))  # 7 mm closer
    cc.SetDiscreteState(0, x)
    sim.AdvanceTo(1.2)

    def mean(name, t0, t1):
        log = h.loggers[name].FindLog(root)
        t, d = log.sample_times(), log.data().T
        return d[(t >= t0) & (t <= t1)].mean(axis=0)

    d_left, d_right, d_comb = (mean(n, 1.0, 1.2) - mean(n, 0.2, 0.4)
                               for n in ("left_wrench", "right_wrench", "combined_wrench"))
    print("squeeze: left", d_left.round(2), "right", d_right.round(2), "combined", d_comb.round(3))
    cfg = h.cfg
    assert contact_detected(d_left, cfg.force_threshold_n, cfg.moment_threshold_nm)
    assert contact_detected(d_right, cfg.force_threshold_n, cfg.moment_threshold_nm)
    # combined: SLAC must not see the squeeze as contact, so each component stays under its
    # threshold with a margin of half of it (room for a disturbance of the same size on top). The
    # window ends at 1.2 s: held longer the harness controller (not SLAC's) winds its joints up
    # against the welds and the combined estimate drifts (docs/landing.md, "Known issue").
    assert not contact_detected(d_comb, 0.5 * cfg.force_threshold_n, 0.5 * cfg.moment_threshold_nm), d_comb
    sc = h.slac.GetMyContextFromRoot(root)
    assert h.slac.GetOutputPort("contact").Eval(sc)[0] == 0.0
    assert h.slac.GetOutputPort("mode").Eval(sc)[0] == L.Mode.IDLE


@pytest.mark.slow
@pytest.mark.parametrize("tilt,axis", [(0.0, "pitch"), (10.0, "pitch"), (15.0, "pitch")])
def test_landing_on_unknown_tilt(tilt, axis):
    h, logs, m = run_landing_harness(study_config(tilt, axis), duration=30.0)
    lm = m["landing"]
    assert m["landed"], lm
    assert lm["settled"], "released on the time limit"
    assert lm["final_tilt_error_deg"] < 1.0
    assert lm["peak_force_n"] < 60.0
