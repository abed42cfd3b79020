"""The plant-step benchmark runs (hold, and a replayed motion) and reports plausible numbers."""
import numpy as np

from pmaf_drake.benchmark import plant_speed
from pmaf_drake.scenario import load_scenario


def test_hold_and_replay_time_the_plant():
    scenario = load_scenario()
    r = plant_speed.time_replay(scenario, None, None, 0.05, hold=True)
    assert r["step_us"] > 0 and r["rtf"] > 0
    # a replayed motion: the start joints held through two samples
    q0 = np.r_[scenario.robot.q_left, scenario.robot.q_right]
    t = np.array([0.0, 1.0])
    diagram, plant = plant_speed.build_replay(scenario, t, np.column_stack([q0, q0]))
    from pydrake.systems.analysis import Simulator

    sim = Simulator(diagram)
    sim.Initialize()
    sim.AdvanceTo(0.05)
    x_left = plant.get_state_output_port(plant.GetModelInstanceByName("left_panda")).Eval(
        plant.GetMyContextFromRoot(sim.get_context()))
    np.testing.assert_allclose(x_left[:7], scenario.robot.q_left, atol=2e-3)
