"""Cost of the plant step alone (two Pandas, welded tray, cup; SAP at 1 ms) on the real motion.

    python -m pmaf_drake.benchmark.plant_speed                      # default scene, 8 s of motion
    python -m pmaf_drake.benchmark.plant_speed --hold               # arms holding still
    python -m pmaf_drake.benchmark.plant_speed --contact_model point --repeats 3
    python -m pmaf_drake.benchmark.plant_speed --cup_contact hydroelastic

The arms' commanded joints of a full run of the scenario (planner + controller, logged at 100 Hz)
are recorded once (cached under ``--cache``) and replayed as desired states [q; q̇] through a
first-order hold, so the plant moves as in the closed loop while no Python system runs at 1 kHz:
what is timed is MultibodyPlant + SceneGraph (and the 100 Hz gravity feed-forward, as in the
station). Prints the wall time per plant step (median over the repeats) and the real-time factor.
"""
from __future__ import annotations

import argparse
import hashlib
import time
from pathlib import Path

import numpy as np


def record_motion(scenario, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """(t, q) of the controller's commanded joints (14) in a full run of ``scenario``."""
    from pydrake.systems.analysis import Simulator

    from pmaf_drake.station import add_loggers, build_station

    station = build_station(scenario, prebuild_callback=add_loggers)
    simulator = Simulator(station.diagram)
    simulator.Initialize()
    simulator.AdvanceTo(duration)
    log = station.loggers["commanded_joints"].FindLog(simulator.get_context())
    return log.sample_times().copy(), log.data().copy()


def build_replay(scenario, t: np.ndarray, q: np.ndarray, hold: bool = False):
    """Plant + SceneGraph + gravity feed-forward as in the station, desired states from (t, q)."""
    from pydrake.multibody.plant import AddMultibodyPlant, ContactModel, MultibodyPlantConfig
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, Demultiplexer, Multiplexer, TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from pmaf_drake.scene import add_dual_panda_scene, start_desired_state
    from pmaf_drake.systems.gravity import GravityFeedforward
    from pmaf_drake.systems.sample_hold import SampleAndHold

    sim = scenario.simulation
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=sim.time_step, discrete_contact_approximation="sap",
        contact_model="hydroelastic_with_fallback" if sim.contact_model != "point" else "point"), builder)
    scene = add_dual_panda_scene(plant, scenario.robot.q_left, scenario.robot.q_right, finalize=False,
                                 cup_contact=sim.cup_contact)
    if sim.contact_model == "point":
        plant.set_contact_model(ContactModel.kPoint)
    plant.Finalize()
    gravity = builder.AddSystem(GravityFeedforward(plant, scene))
    x0 = plant.GetPositionsAndVelocities(plant.CreateDefaultContext())
    zoh = builder.AddSystem(SampleAndHold(1.0 / max(sim.gravity_feedforward_rate_hz, 1.0), x0))
    builder.Connect(plant.get_state_output_port(), zoh.get_input_port())
    builder.Connect(zoh.get_output_port(), gravity.GetInputPort("plant_state"))
    builder.Connect(gravity.GetOutputPort("left_actuation"), plant.get_actuation_input_port(scene.left))
    builder.Connect(gravity.GetOutputPort("right_actuation"), plant.get_actuation_input_port(scene.right))
    if hold:
        for arm, x_d in zip(scene.arms, start_desired_state(scene)):
            src = builder.AddSystem(ConstantVectorSource(x_d))
            builder.Connect(src.get_output_port(), plant.get_desired_state_input_port(arm))
    else:
        traj = PiecewisePolynomial.FirstOrderHold(t, q)
        src = builder.AddSystem(TrajectorySource(traj, output_derivative_order=1))
        # [q (14), q̇ (14)] -> [q_l, q̇_l], [q_r, q̇_r]
        demux = builder.AddSystem(Demultiplexer([7, 7, 7, 7]))
        builder.Connect(src.get_output_port(), demux.get_input_port())
        for k, arm in enumerate(scene.arms):
            mux = builder.AddSystem(Multiplexer([7, 7]))
            builder.Connect(demux.get_output_port(k), mux.get_input_port(0))
            builder.Connect(demux.get_output_port(2 + k), mux.get_input_port(1))
            builder.Connect(mux.get_output_port(), plant.get_desired_state_input_port(arm))
    return builder.Build(), plant


def time_replay(scenario, t, q, duration: float, hold: bool = False) -> dict:
    from pydrake.systems.analysis import Simulator

    diagram, plant = build_replay(scenario, t, q, hold=hold)
    simulator = Simulator(diagram)
    simulator.Initialize()
    w0, c0 = time.perf_counter(), time.thread_time()
    simulator.AdvanceTo(duration)
    wall, cpu = time.perf_counter() - w0, time.thread_time() - c0
    steps = duration / scenario.simulation.time_step
    return {"wall_s": wall, "cpu_s": cpu, "step_us": 1e6 * wall / steps, "cpu_step_us": 1e6 * cpu / steps,
            "rtf": duration / wall}


def main(argv=None) -> int:
    from pmaf_drake.scenario import load_scenario

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario_name", default="dual_arm_static_1")
    ap.add_argument("--scenario_text", default=None, help="YAML merged on top of the scenario")
    ap.add_argument("--duration", type=float, default=8.0, help="simulated seconds timed")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--hold", action="store_true", help="arms hold their start joints")
    ap.add_argument("--contact_model", choices=("hydroelastic_with_fallback", "point"), default=None)
    ap.add_argument("--cup_contact", choices=("feet", "hydroelastic"), default=None,
                    help="cup model (default: the scenario's simulation.cup_contact)")
    ap.add_argument("--cache", default="/tmp/pmaf_drake_plant_speed", help="directory of recorded motions")
    a = ap.parse_args(argv)
    scenario = load_scenario(name=a.scenario_name, text=a.scenario_text)
    if a.contact_model:
        scenario.simulation.contact_model = a.contact_model
    if a.cup_contact:
        scenario.simulation.cup_contact = a.cup_contact
    t = q = None
    if not a.hold:
        key = f"{scenario.name}|{a.scenario_text}|{a.duration}|{scenario.simulation.cup_contact}"
        key = hashlib.sha1(key.encode()).hexdigest()[:12]
        path = Path(a.cache) / f"{scenario.name}_{key}.npz"
        if path.exists():
            data = np.load(path)
            t, q = data["t"], data["q"]
        else:
            print(f"recording {a.duration} s of the closed loop ({scenario.name}) ...")
            t, q = record_motion(scenario, a.duration)
            path.parent.mkdir(parents=True, exist_ok=True)
            np.savez(path, t=t, q=q)
    runs = [time_replay(scenario, t, q, a.duration, hold=a.hold) for _ in range(a.repeats)]
    med = {k: float(np.median([r[k] for r in runs])) for k in runs[0]}
    what = "hold" if a.hold else "replayed motion"
    print(f"plant step ({scenario.name}, {scenario.simulation.contact_model}, cup {scenario.simulation.cup_contact}, {what}): "
          f"{med['step_us']:.0f} us wall ({med['cpu_step_us']:.0f} us cpu) per 1 ms step, "
          f"real-time factor {med['rtf']:.2f}; runs: " + ", ".join(f"{r['step_us']:.0f}" for r in runs))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
