"""External wrench at each end effector, estimated from joint torques as a torque-sensing arm does.

Per arm, from its state and the torque its joints apply (``plant.get_net_actuation_output_port(arm)``,
which already contains the joint PD and whatever enters the actuation input port):

    τ_ext = C(q, v) v + d v − τ_g(q) − τ_act            (quasi-static: M v̇ ≈ 0)
    F_ee  = (J_eeᵀ)⁺ τ_ext  = (J Jᵀ + λ² I)⁻¹ J τ_ext     ([f; m] at the ee point, world axes)

with τ_g the plant's generalized gravity force, C v its bias term (optional), d the joints' viscous
damping. Contact results are NOT used: they are only the tests' oracle. The wrench is the one the
environment (tray, table...) exerts on the arm at ``panda_ee``; with two arms the combined wrench of
Eq. (50) is taken about the midpoint of the two ee points (the CDTS absolute position).
"""
from __future__ import annotations

from typing import Mapping

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer

from pmaf_drake.errors import SensorError
from pmaf_drake.slac.wrench import combine_bimanual_wrench

# Layout of the cached result per arm: wrench(6), ee position(3).
_PER_ARM = 9



def arm_velocity_layout(plant, instance, name: str, who: str):
    """An arm's velocity layout in ``plant``: (n, its velocity indices in the plant (sorted), their
    joint damping, for each actuator its position in the arm's velocity vector). Refuses an arm with
    quaternion joints or without one actuator per velocity, naming ``who`` and the arm."""
    n = plant.num_velocities(instance)
    if plant.num_positions(instance) != n:
        raise ValueError(f"{who}: arm {name!r} has quaternion joints; not supported")
    v_idx, d = [], []
    for j in plant.GetJointIndices(instance):
        joint = plant.get_joint(j)
        for k in range(joint.num_velocities()):
            v_idx.append(joint.velocity_start() + k)
            d.append(joint.default_damping_vector()[k])
    order = np.argsort(v_idx)
    v_idx, d = np.asarray(v_idx, dtype=int)[order], np.asarray(d, dtype=float)[order]
    act = [plant.get_joint_actuator(a) for a in plant.GetJointActuatorIndices(instance)]
    if len(act) != n:
        raise ValueError(f"{who}: arm {name!r} must have one actuator per velocity "
                         f"({len(act)} actuators, {n} velocities)")
    act_to_v = np.array([int(np.searchsorted(v_idx, a.joint().velocity_start())) for a in act])
    return n, v_idx, d, act_to_v

class WrenchEstimator(LeafSystem):
    """Input ports, per arm ``name`` (e.g. ``left``, ``right``):
      - ``{name}_state`` (2 n): ``[q; v]`` of the arm (``plant.get_state_output_port(instance)``);
      - ``{name}_actuation`` (n): joint torques the arm applies
        (``plant.get_net_actuation_output_port(instance)``).
    Output ports:
      - ``{name}_wrench`` (6): ``[f, m]`` at the arm's ``ee_frame`` origin, world axes;
      - ``{name}_ee_position`` (3);
      - with exactly two arms: ``combined_wrench`` (6), Eq. (50) about ``absolute_position`` (3),
        the midpoint of the first and second arm's ee points (first = "left" = robot 1).

    ``plant`` must be finalized and outlive the system; it is used on a private scratch context.
    """

    def __init__(self, plant: MultibodyPlant, arms: Mapping[str, object], *,
                 ee_frame_name: str = "panda_ee", damping: float = 1e-3,
                 include_bias: bool = True):
        super().__init__()
        if not plant.is_finalized():
            raise ValueError("WrenchEstimator: the plant must be finalized")
        if not arms:
            raise ValueError("WrenchEstimator: give at least one arm {name: model_instance}")
        if not (np.isfinite(damping) and damping >= 0):
            raise ValueError(f"WrenchEstimator: damping must be finite and >= 0, got {damping}")
        self._plant = plant
        self._ctx = plant.CreateDefaultContext()  # scratch: rewritten on every evaluation
        self._world = plant.world_frame()
        self._damping = float(damping)
        self._bias = include_bias
        self._names = list(arms)
        self._arms = []
        for name, instance in arms.items():
            n, v_idx, d, act_to_v = arm_velocity_layout(plant, instance, name, "WrenchEstimator")
            self._arms.append(dict(
                name=name, instance=instance, n=n, v_idx=v_idx, damping=d, act_to_v=act_to_v,
                frame=plant.GetFrameByName(ee_frame_name, instance),
                state=self.DeclareVectorInputPort(f"{name}_state", 2 * n),
                actuation=self.DeclareVectorInputPort(f"{name}_actuation", n),
            ))
        tickets = {a["state"].ticket() for a in self._arms} | {a["actuation"].ticket() for a in self._arms}
        n_out = _PER_ARM * len(self._arms) + (9 if len(self._arms) == 2 else 0)
        self._cache = self.DeclareCacheEntry(
            "wrenches", ValueProducer(allocate=AbstractValue.Make(np.zeros(n_out)).Clone,
                                      calc=self._calc), tickets)
        prereq = {self._cache.ticket()}
        for k, a in enumerate(self._arms):
            o = _PER_ARM * k
            self.DeclareVectorOutputPort(f"{a['name']}_wrench", 6,
                                         self._slicer(o, 6), prerequisites_of_calc=prereq)
            self.DeclareVectorOutputPort(f"{a['name']}_ee_position", 3,
                                         self._slicer(o + 6, 3), prerequisites_of_calc=prereq)
        if len(self._arms) == 2:
            o = _PER_ARM * 2
            self.DeclareVectorOutputPort("combined_wrench", 6, self._slicer(o, 6),
                                         prerequisites_of_calc=prereq)
            self.DeclareVectorOutputPort("absolute_position", 3, self._slicer(o + 6, 3),
                                         prerequisites_of_calc=prereq)

    def _slicer(self, start: int, size: int):
        def calc(context, output: BasicVector):
            output.SetFromVector(self._cache.Eval(context)[start:start + size])
        return calc

    def _calc(self, context, abstract_value) -> None:
        plant, ctx = self._plant, self._ctx
        out = abstract_value.get_mutable_value()
        inputs = []
        for a in self._arms:
            x = a["state"].Eval(context)
            tau_in = a["actuation"].Eval(context)
            if not (np.isfinite(x).all() and np.isfinite(tau_in).all()):
                raise SensorError(f"WrenchEstimator: arm {a['name']!r} state or actuation contains NaN/inf")
            n = a["n"]
            plant.SetPositionsAndVelocities(ctx, a["instance"], x)
            inputs.append((x, tau_in))
        tau_g_all = plant.CalcGravityGeneralizedForces(ctx)
        bias_all = plant.CalcBiasTerm(ctx) if self._bias else None
        for k, a in enumerate(self._arms):
            idx, n = a["v_idx"], a["n"]
            x, tau_in = inputs[k]
            tau_act = np.empty(n)
            tau_act[a["act_to_v"]] = tau_in
            # M v̇ + C v = τ_g + τ_act − d v + τ_ext  (v̇ ≈ 0)
            tau_ext = -tau_act - tau_g_all[idx] + a["damping"] * x[n:]
            if bias_all is not None:
                tau_ext += bias_all[idx]
            J = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, a["frame"],
                                                  np.zeros(3), self._world, self._world)[:, idx]
            A = J @ J.T
            A[np.diag_indices(6)] += self._damping ** 2
            mf = np.linalg.solve(A, J @ tau_ext)
            o = _PER_ARM * k
            out[o:o + 3] = mf[3:]
            out[o + 3:o + 6] = mf[:3]
            out[o + 6:o + 9] = a["frame"].CalcPoseInWorld(ctx).translation()
        if len(self._arms) == 2:
            pl, pr = out[6:9], out[_PER_ARM + 6:_PER_ARM + 9]
            o = 2 * _PER_ARM
            out[o:o + 6] = combine_bimanual_wrench(out[0:6], out[_PER_ARM:_PER_ARM + 6], pl, pr)
            out[o + 6:o + 9] = 0.5 * (pl + pr)
