"""External wrench at each end effector from a generalized-momentum observer (docs/wrench.md).

Beside the quasi-static :class:`~pmaf_drake.systems.wrench_estimator.WrenchEstimator` (same input
ports, same output names and sign): per arm the residual of
:mod:`pmaf_drake.slac.momentum_observer`, r → τ_ext with time constant 1/K, from the arm's state and
the torque its joints apply (``plant.get_net_actuation_output_port(arm)``), with the mass matrix,
the bias term C v and Ṁ v (a central difference of M along v) taken from the plant on a private
scratch context. Unlike the quasi-static estimate it accounts for M v̇, so the arm's own
accelerations (CoSTP task switches) do not read as contact. The wrench is the one the environment
(tray, table, an obstacle...) exerts on the arm at ``panda_ee``, world axes, ``[f, m]``.

The residual is discrete state updated every ``period`` (the plant's step); the outputs are
computed from the state, so they hold the last sample's value.
"""
from __future__ import annotations

from typing import Mapping

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, LeafSystem

from pmaf_drake.errors import SensorError
from pmaf_drake.slac.momentum_observer import (ObserverState, coriolis_transpose_term, ee_wrench_from_joint_torque,
                                               mass_matrix_rate_times_v, observer_step)
from pmaf_drake.slac.wrench import combine_bimanual_wrench
from pmaf_drake.systems.wrench_estimator import arm_velocity_layout

#: Observer gain K [1/s]: the residual follows τ_ext with a 20 ms time constant.
DEFAULT_GAIN = 50.0


class MomentumObserverWrenchEstimator(LeafSystem):
    """Input ports, per arm ``name``: ``{name}_state`` (2 n, ``[q; v]``), ``{name}_actuation`` (n,
    joint torques in actuator order). Output ports: ``{name}_residual`` (n, the external joint
    torque estimate r), ``{name}_wrench`` (6, ``[f, m]`` at the arm's ``ee_frame`` origin),
    ``{name}_ee_position`` (3); with two arms ``combined_wrench`` (6, Eq. 50 about the midpoint of
    the ee points) and ``absolute_position`` (3).

    ``plant`` must be finalized and outlive the system. ``period``: sample period [s] (the plant's
    time step); ``gain``: K [1/s], ``gain * period`` must be below 1.
    """

    def __init__(self, plant: MultibodyPlant, arms: Mapping[str, object], *, period: float = 1e-3,
                 gain: float = DEFAULT_GAIN, ee_frame_name: str = "panda_ee", damping: float = 1e-3):
        super().__init__()
        if not plant.is_finalized():
            raise ValueError("MomentumObserverWrenchEstimator: the plant must be finalized")
        if not arms:
            raise ValueError("MomentumObserverWrenchEstimator: give at least one arm {name: model_instance}")
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f"MomentumObserverWrenchEstimator: period must be > 0, got {period}")
        if not (np.isfinite(gain) and gain > 0 and gain * period < 1.0):
            raise ValueError(f"MomentumObserverWrenchEstimator: gain must be > 0 with gain * period < 1, "
                             f"got gain {gain}, period {period}")
        self._plant = plant
        self._ctx = plant.CreateDefaultContext()  # scratch: rewritten on every update
        self._world = plant.world_frame()
        self._period = float(period)
        self._gain = float(gain)
        self._damping = float(damping)
        self._arms = []
        for name, instance in arms.items():
            n, v_idx, d, act_to_v = arm_velocity_layout(plant, instance, name, "MomentumObserverWrenchEstimator")
            self._arms.append(dict(
                name=name, instance=instance, n=n, v_idx=v_idx, damping=d, act_to_v=act_to_v,
                frame=plant.GetFrameByName(ee_frame_name, instance),
                state=self.DeclareVectorInputPort(f"{name}_state", 2 * n),
                actuation=self.DeclareVectorInputPort(f"{name}_actuation", n),
                xd=self.DeclareDiscreteState(ObserverState.empty(n).to_vector()),
            ))
        self._all_v = np.concatenate([a["v_idx"] for a in self._arms])
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)
        for a in self._arms:
            deps = {self.discrete_state_ticket(a["xd"])}
            self.DeclareVectorOutputPort(f"{a['name']}_residual", a["n"], self._residual_calc(a),
                                         prerequisites_of_calc=deps)
            self.DeclareVectorOutputPort(f"{a['name']}_wrench", 6, self._wrench_calc(a),
                                         prerequisites_of_calc={self.xd_ticket(), a["state"].ticket()})
            self.DeclareVectorOutputPort(f"{a['name']}_ee_position", 3, self._ee_calc(a),
                                         prerequisites_of_calc={a["state"].ticket()})
        if len(self._arms) == 2:
            deps = {self.xd_ticket()} | {a["state"].ticket() for a in self._arms}
            self.DeclareVectorOutputPort("combined_wrench", 6, self._calc_combined, prerequisites_of_calc=deps)
            self.DeclareVectorOutputPort("absolute_position", 3, self._calc_absolute, prerequisites_of_calc=deps)

    @property
    def gain(self) -> float:
        """The observer gain K [1/s]."""
        return self._gain

    # ------------------------------------------------------------------ update
    def _mass_matrix_at(self, q_arms: np.ndarray) -> np.ndarray:
        """The plant's mass matrix with every arm at its part of ``q_arms`` (their concatenation)."""
        k = 0
        for a in self._arms:
            self._plant.SetPositions(self._ctx, a["instance"], q_arms[k:k + a["n"]])
            k += a["n"]
        return self._plant.CalcMassMatrix(self._ctx)[np.ix_(self._all_v, self._all_v)]

    def _update(self, context, discrete_state):
        plant, ctx = self._plant, self._ctx
        xs, taus = [], []
        for a in self._arms:
            x = a["state"].Eval(context)
            tau_in = a["actuation"].Eval(context)
            if not (np.isfinite(x).all() and np.isfinite(tau_in).all()):
                raise SensorError(f"MomentumObserverWrenchEstimator: arm {a['name']!r} state or actuation "
                                  "contains NaN/inf")
            xs.append(x)
            taus.append(tau_in)
        q = np.concatenate([x[:a["n"]] for x, a in zip(xs, self._arms)])
        v = np.concatenate([x[a["n"]:] for x, a in zip(xs, self._arms)])
        # The arms are separate trees: perturbing all of them at once gives each arm's Ṁ v.
        M_dot_v = mass_matrix_rate_times_v(self._mass_matrix_at, q, v)
        for x, a in zip(xs, self._arms):
            plant.SetPositionsAndVelocities(ctx, a["instance"], x)
        M = plant.CalcMassMatrix(ctx)[np.ix_(self._all_v, self._all_v)]
        C_v = plant.CalcBiasTerm(ctx)[self._all_v]
        tau_g = plant.CalcGravityGeneralizedForces(ctx)[self._all_v]
        p_all = M @ v
        beta_all = tau_g + coriolis_transpose_term(M_dot_v, C_v)
        k = 0
        for x, tau_in, a in zip(xs, taus, self._arms):
            n = a["n"]
            sl = slice(k, k + n)
            k += n
            tau = np.empty(n)
            tau[a["act_to_v"]] = tau_in
            beta = beta_all[sl] + tau - a["damping"] * x[n:]
            state = ObserverState.from_vector(context.get_discrete_state(a["xd"]).value(), n)
            new = observer_step(state, p_all[sl], beta, self._gain, self._period)
            discrete_state.get_mutable_vector(a["xd"]).SetFromVector(new.to_vector())

    # ------------------------------------------------------------------ outputs
    def _residual(self, context, a) -> np.ndarray:
        return ObserverState.from_vector(context.get_discrete_state(a["xd"]).value(), a["n"]).residual

    def _wrench_and_point(self, context, a):
        x = a["state"].Eval(context)
        self._plant.SetPositions(self._ctx, a["instance"], x[:a["n"]])
        J = self._plant.CalcJacobianSpatialVelocity(self._ctx, JacobianWrtVariable.kV, a["frame"], np.zeros(3),
                                                    self._world, self._world)[:, a["v_idx"]]
        return (ee_wrench_from_joint_torque(J, self._residual(context, a), self._damping),
                a["frame"].CalcPoseInWorld(self._ctx).translation())

    def _residual_calc(self, a):
        def calc(context, output: BasicVector):
            output.SetFromVector(self._residual(context, a))
        return calc

    def _wrench_calc(self, a):
        def calc(context, output: BasicVector):
            output.SetFromVector(self._wrench_and_point(context, a)[0])
        return calc

    def _ee_calc(self, a):
        def calc(context, output: BasicVector):
            x = a["state"].Eval(context)
            self._plant.SetPositions(self._ctx, a["instance"], x[:a["n"]])
            output.SetFromVector(a["frame"].CalcPoseInWorld(self._ctx).translation())
        return calc

    def _calc_combined(self, context, output: BasicVector):
        (wl, pl), (wr, pr) = (self._wrench_and_point(context, a) for a in self._arms)
        output.SetFromVector(combine_bimanual_wrench(wl, wr, pl, pr))

    def _calc_absolute(self, context, output: BasicVector):
        pl, pr = (self._wrench_and_point(context, a)[1] for a in self._arms)
        output.SetFromVector(0.5 * (pl + pr))
