"""``MultiAgentPlanner``: the predictive multi-agent planner (paper §IV) as a 100 Hz Drake system.

A thin wrapper around :func:`pmaf_drake.planning.planner.planner_step`: the whole planner state
(:class:`PlannerState`) lives in the Context as one abstract state, updated by a periodic unrestricted
update every T_c = 1 / ``config.rate_hz``. Every output is computed from that state only (no direct
feedthrough), so the measured position may be fed back from the reference (point-mass mode).
With ``config.speculate`` the next cycle's prediction is started at the end of each update in a
worker thread and used only if the next cycle's inputs equal the guessed ones
(:mod:`pmaf_drake.planning.speculation`): the outputs are the same with and without it.

Input ports
  obstacles           10 per obstacle [center, radii, velocity, valid] (docs/architecture.md)
  absolute_position   3, the measured absolute position (used for ``d_min``; the planner is open loop
                      like the authors' code, its real agent integrates its own state)
  absolute_jacobian   42, the 3x14 absolute-position Jacobian, row-major (optional: guidance forces)
  joint_positions     14, [q_left, q_right] (optional: joint-limit guidance)
Output ports
  reference (6) [p, v]; d_min (1) distance from the measured position to the nearest obstacle surface;
  best_agent (1); agent_costs (n_a); predicted_paths (abstract tuple of (k_i, 3) arrays);
  status (1, see planning.planner.STATUS_*); reached (1, within the goal tolerance).
"""
from __future__ import annotations

import time
from typing import Callable, Optional

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from pmaf_drake.errors import SensorError
from pmaf_drake.interfaces import OBSTACLE_STRIDE
from pmaf_drake.planning.config import PlannerConfig
from pmaf_drake.planning.agents import rollout
from pmaf_drake.planning.planner import (PlannerState, initial_state, make_consts, next_prediction_args,
                                         planner_step, uninitialized_state)
from pmaf_drake.planning.speculation import SpeculativePredictor


class MultiAgentPlanner(LeafSystem):
    def __init__(self, config: PlannerConfig, goal, n_obstacles: int, seed: int = 0, goal_tolerance: float = 0.01,
                 start_position=None, q_min=None, q_max=None, timing_log: Optional[list] = None,
                 body_boxes=None, obstacle_forecast: Optional[Callable[[float], np.ndarray]] = None,
                 reach_map=None):
        """``timing_log``: optional list that receives the wall time (s) of every update (diagnostics only).
        ``body_boxes``: the carried assembly's boxes for ``config.body == 'carried'``
        (:func:`pmaf_drake.scene.planner_body_boxes`).
        ``reach_map``: the arms' reach map when the cost reads it (:func:`pmaf_drake.scene.planner_reach_map`).
        ``obstacle_forecast``: t -> the obstacle input the planner will read at time t, when that is
        known ahead (ground-truth obstacles: ``ObstacleSource.obstacles_at``); with ``config.speculate``
        the next cycle's prediction is then started on the forecast, so moving obstacles are guessed
        too. A wrong forecast only costs the early start: the cycle checks its real input."""
        super().__init__()
        if q_min is None or q_max is None:
            from pmaf_drake.robot import Q_MAX, Q_MIN

            q_min, q_max = np.r_[Q_MIN, Q_MIN], np.r_[Q_MAX, Q_MAX]
        self._consts = make_consts(config, goal, n_obstacles, seed, goal_tolerance, q_min, q_max, body_boxes,
                                   reach_map)
        self.n_obstacles = int(n_obstacles)
        self.n_agents = self._consts.n_agents
        self.heuristics = list(self._consts.heuristics)
        self.period = 1.0 / config.rate_hz
        self._timing = timing_log
        # Scratch, not state: a cache of one precomputed rollout keyed by its full argument list.
        self.speculation = SpeculativePredictor() if config.speculate and config.kind == "cfp" else None
        self._forecast = obstacle_forecast
        self._obstacles = self.DeclareVectorInputPort("obstacles", OBSTACLE_STRIDE * self.n_obstacles)
        self._position = self.DeclareVectorInputPort("absolute_position", 3)
        self._jacobian = self.DeclareVectorInputPort("absolute_jacobian", 42)
        self._joints = self.DeclareVectorInputPort("joint_positions", 14)
        s0 = (uninitialized_state(self._consts) if start_position is None
              else initial_state(self._consts, start_position))
        self._state_index = self.DeclareAbstractState(AbstractValue.Make(s0))
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.period, 0.0, self._update)
        # The same cycle on demand (CalcForcedUnrestrictedUpdate), for tests and manual stepping.
        self.DeclareForcedUnrestrictedUpdateEvent(self._update)
        ticket = {self.abstract_state_ticket(self._state_index)}
        self.DeclareVectorOutputPort("reference", 6, self._calc_reference, prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("d_min", 1, lambda c, o: o.SetAtIndex(0, self._s(c).d_min),
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("best_agent", 1, lambda c, o: o.SetAtIndex(0, float(self._s(c).best)),
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("agent_costs", self.n_agents,
                                     lambda c, o: o.SetFromVector(np.asarray(self._s(c).costs, float)),
                                     prerequisites_of_calc=ticket)
        self.DeclareAbstractOutputPort("predicted_paths", lambda: AbstractValue.Make(tuple()),
                                       lambda c, o: o.set_value(tuple(self._s(c).paths)),
                                       prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("status", 1, lambda c, o: o.SetAtIndex(0, float(self._s(c).status)),
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("reached", 1, lambda c, o: o.SetAtIndex(0, float(self._s(c).reached)),
                                     prerequisites_of_calc=ticket)

    # -- state ----------------------------------------------------------------------------------
    def _s(self, context) -> PlannerState:
        return context.get_abstract_state(self._state_index).get_value()

    def get_planner_state(self, context) -> PlannerState:
        """The planner state stored in ``context`` (read only)."""
        return self._s(context)

    def set_start_position(self, context, start_position) -> None:
        """(Re)starts the plan from ``start_position`` in this context."""
        context.get_mutable_abstract_state(self._state_index).set_value(initial_state(self._consts, start_position))

    @property
    def consts(self):
        return self._consts

    # -- update ---------------------------------------------------------------------------------
    def _update(self, context, state):
        t0 = time.perf_counter()
        s = self._s(context)
        measured = self._position.Eval(context) if self._position.HasValue(context) else None
        if not s.initialized:
            if measured is None:
                raise ValueError("MultiAgentPlanner: no start position; pass start_position= or connect "
                                 "absolute_position")
            s = initial_state(self._consts, measured)
        obstacles = np.asarray(self._obstacles.Eval(context), float)
        m = obstacles.reshape(self.n_obstacles, OBSTACLE_STRIDE)
        valid = m[:, 9] > 0.5
        if not np.all(np.isfinite(m[valid])):  # entries of absent (valid = 0) obstacles are ignored
            bad = [int(i) for i in np.flatnonzero(valid & ~np.all(np.isfinite(m), axis=1))]
            raise SensorError(f"MultiAgentPlanner: obstacle input has NaN/inf for valid obstacle(s) {bad} "
                              f"at t={context.get_time():.3f}")
        if measured is not None and not np.all(np.isfinite(measured)):
            raise SensorError(f"MultiAgentPlanner: absolute_position is not finite at t={context.get_time():.3f}")
        J = self._jacobian.Eval(context) if self._jacobian.HasValue(context) else None
        q = self._joints.Eval(context) if self._joints.HasValue(context) else None
        new, _ = planner_step(self._consts, s, obstacles, jacobian=J, joints=q, measured=measured,
                              predict=self.speculation or rollout)
        state.get_mutable_abstract_state(self._state_index).set_value(new)
        if self.speculation is not None:
            self._speculate(context.get_time(), new, obstacles, J, q)
        if self._timing is not None:
            self._timing.append(time.perf_counter() - t0)

    def _speculate(self, t, new, obstacles, J, q) -> None:
        """Start the next cycle's prediction (see planning/speculation.py) on the best guess of its
        inputs: the forecast obstacles at the next update time when a forecast is known, else this
        cycle's obstacles, started only when they did not change since the last cycle. With guidance
        forces the rollouts depend on J and q as well, which move with the arms."""
        cfg = self._consts.config
        guided = cfg.k_manip > 0.0 or cfg.k_jl > 0.0
        if self._forecast is not None and not guided:
            # Drake's next periodic update time (offset 0): the next multiple of the period, computed
            # as Drake computes it, so that the forecast is the very input of that update.
            t_next = (round(t / self.period) + 1) * self.period
            guess = np.asarray(self._forecast(t_next), float)
            self.speculation.launch(next_prediction_args(self._consts, new, guess, J, q))
            return
        # built only if the inputs repeated (launch checks that first)
        self.speculation.launch(lambda: next_prediction_args(self._consts, new, obstacles, J, q),
                                inputs=(obstacles, J, q) if guided else obstacles)

    def _calc_reference(self, context, output):
        s = self._s(context)
        if not s.initialized:
            raise ValueError("MultiAgentPlanner: reference requested before the start position is known; pass "
                             "start_position= or call set_start_position(context, p)")
        v = np.zeros(3) if (s.reached or self._consts.kind == "none") else s.v
        output.SetFromVector(np.concatenate([s.p, v]))
