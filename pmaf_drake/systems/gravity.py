"""Gravity feed-forward torques for the two arms (the joint PD of the plant does not compensate
gravity).

For each arm: tau = -g(q)[arm] + s * J_v,ee(q)[:, arm]^T [0, 0, m_payload g / 2]

- ``-g(q)`` is the torque that balances the arm's own weight (``CalcGravityGeneralizedForces``
  returns the generalized force of gravity, so its negative is the compensation);
- the second term carries half of the payload (tray + cup) at each ``panda_ee`` origin: the force
  the hand must apply upwards, mapped through the translational Jacobian's transpose. With the
  payload's centre of mass at the midpoint of the two ee origins the two halves also balance
  its moment.
- ``s`` is the optional scalar input ``payload_scale`` (1 when not connected): 0 once the tray has
  been released, values in between while a landing hands the load over to a surface.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable, ModelInstanceIndex
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer


class GravityFeedforward(LeafSystem):
    """Gravity compensation torque for each arm plus the arm's share of the payload weight.

    Input ports:
      - ``plant_state``: the full plant state ``[q; v]`` (``plant.get_state_output_port()``).
      - ``payload_scale`` (1, optional): scales the payload share; 1.0 when not connected.
    Output ports:
      - ``left_actuation``, ``right_actuation`` (7 each): for
        ``plant.get_actuation_input_port(left / right instance)``.

    ``plant`` must be finalized and outlive this system; it is only used for kinematics on a
    private scratch context (no state lives there).
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        left_instance,
        right_instance: ModelInstanceIndex | None = None,
        *,
        payload_mass: float | None = None,
        ee_frame_name: str = "panda_ee",
    ):
        """``GravityFeedforward(plant, scene_handles)`` (arms and payload mass from the
        :class:`pmaf_drake.scene.SceneHandles`) or ``GravityFeedforward(plant, left_instance,
        right_instance, payload_mass=...)`` (payload mass 0 unless given)."""
        super().__init__()
        if right_instance is None:
            handles = left_instance
            if not all(hasattr(handles, a) for a in ("left", "right", "payload_mass")):
                raise ValueError("GravityFeedforward: pass SceneHandles, or both arm model instances")
            left_instance, right_instance = handles.left, handles.right
            if payload_mass is None:
                payload_mass = handles.payload_mass
        if payload_mass is None:
            payload_mass = 0.0
        if not plant.is_finalized():
            raise ValueError("GravityFeedforward: the plant must be finalized")
        if not (np.isfinite(payload_mass) and payload_mass >= 0.0):
            raise ValueError(f"GravityFeedforward: payload_mass must be finite and >= 0, got {payload_mass}")
        self._plant = plant
        self._scratch = plant.CreateDefaultContext()  # scratch only; rewritten on every calculation
        self._nq = plant.num_positions()
        self._world = plant.world_frame()
        g = np.asarray(plant.gravity_field().gravity_vector())
        self._frames = []
        self._v_idx = []
        for instance in (left_instance, right_instance):
            if plant.num_actuated_dofs(instance) != 7:
                raise ValueError(f"GravityFeedforward: model instance "
                                 f"{plant.GetModelInstanceName(instance)!r} does not have 7 actuated dofs")
            self._frames.append(plant.GetFrameByName(ee_frame_name, instance))
            # Velocity indices of this arm, in actuator order (the actuation port's order).
            idx = []
            for a in plant.GetJointActuatorIndices(instance):
                idx.append(plant.get_joint_actuator(a).joint().velocity_start())
            self._v_idx.append(np.array(idx))
        # Half the payload's weight at each hand: the hand pushes up with -m g / 2.
        self._f_half = -0.5 * payload_mass * g
        self._p_origin = np.zeros(3)

        self._state_port = self.DeclareVectorInputPort("plant_state", plant.num_multibody_states())
        self._scale_port = self.DeclareVectorInputPort("payload_scale", 1)
        cache = self.DeclareCacheEntry(
            "actuation",
            ValueProducer(allocate=AbstractValue.Make(np.zeros(14)).Clone, calc=self._calc_both),
            {self._state_port.ticket(), self._scale_port.ticket()},
        )
        self._cache = cache
        prereq = {cache.ticket()}
        self.DeclareVectorOutputPort("left_actuation", 7, lambda c, out: self._copy(c, out, 0),
                                     prerequisites_of_calc=prereq)
        self.DeclareVectorOutputPort("right_actuation", 7, lambda c, out: self._copy(c, out, 1),
                                     prerequisites_of_calc=prereq)

    def _calc_both(self, context, abstract_value) -> None:
        x = self._state_port.Eval(context)
        if not np.all(np.isfinite(x)):
            raise RuntimeError("GravityFeedforward: the plant state contains NaN/inf")
        scale = self._scale_port.Eval(context)[0] if self._scale_port.HasValue(context) else 1.0
        plant, ctx = self._plant, self._scratch
        plant.SetPositions(ctx, x[: self._nq])
        tau_g = plant.CalcGravityGeneralizedForces(ctx)
        out = np.empty(14)
        f = scale * self._f_half
        for k in range(2):
            idx = self._v_idx[k]
            out[7 * k: 7 * k + 7] = -tau_g[idx]
            if f[2] != 0.0 or f[0] != 0.0 or f[1] != 0.0:
                Jv = plant.CalcJacobianTranslationalVelocity(
                    ctx, JacobianWrtVariable.kV, self._frames[k], self._p_origin, self._world, self._world)
                out[7 * k: 7 * k + 7] += Jv[:, idx].T @ f
        abstract_value.set_value(out)

    def _copy(self, context, output: BasicVector, k: int) -> None:
        value = self._cache.Eval(context)
        output.SetFromVector(value[7 * k: 7 * k + 7])
