"""The plant-step benchmark runs (hold, and a replayed motion) and reports plausible numbers."""
import time

import numpy as np
import pytest

from pmaf_drake.benchmark import plant_speed
from pmaf_drake.scenario import load_scenario


def test_hold_and_replay_time_the_plant():
    scenario = load_scenario()
    t0 = time.perf_counter()
    r = plant_speed.time_replay(scenario, None, None, 0.05, hold=True)
    outer = time.perf_counter() - t0
    # the timed 0.05 s of simulation lie within the call, and the rates are those of 50 steps of 1 ms
    assert 0 < r["wall_s"] <= outer
    steps = 0.05 / scenario.simulation.time_step
    assert r["step_us"] == pytest.approx(1e6 * r["wall_s"] / steps)
    assert r["rtf"] == pytest.approx(scenario.simulation.time_step / (1e-6 * r["step_us"]))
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


def _contacts_after(diagram, plant, t=0.05):
    from pydrake.systems.analysis import Simulator

    sim = Simulator(diagram)
    sim.Initialize()
    sim.AdvanceTo(t)
    results = plant.get_contact_results_output_port().Eval(plant.GetMyContextFromRoot(sim.get_context()))
    return results.num_point_pair_contacts(), results.num_hydroelastic_contacts()


def test_the_scenarios_cup_model_is_the_one_simulated():
    """simulation.cup_contact reaches the plant in the replay and in the station: the cup stands on
    its eight feet (point contacts) or on the hydroelastic cylinder (one contact surface)."""
    from pmaf_drake.station import build_station

    for cup, expected in ((None, (8, 0)), ("hydroelastic", (0, 1))):
        cup_text = "" if cup is None else f"simulation: {{cup_contact: {cup}}}"
        scenario = load_scenario(text=f"{{{cup_text}}}")
        assert scenario.simulation.cup_contact == (cup or "feet")
        diagram, plant = plant_speed.build_replay(scenario, None, None, hold=True)
        assert _contacts_after(diagram, plant) == expected, cup
        # the station holding its start pose (the closed loop's start-up transient rocks the cup
        # for its first 0.5 s, docs/controller.md)
        station = build_station(load_scenario(text=f"{{planner: {{kind: none}}, {cup_text}}}" if cup
                                              else "{planner: {kind: none}}"))
        assert _contacts_after(station.diagram, station.plant) == expected, cup
