"""Monitors that turn SceneGraph and plant quantities into logged signals for the metrics."""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import QueryObject, Role
from pydrake.systems.framework import LeafSystem, ValueProducer


def bounding_radius(shape) -> float:
    """Radius of a sphere about the geometry's own frame origin that encloses ``shape`` (inf when
    the shape kind is not known here: such a geometry is never pre-rejected)."""
    from pydrake.geometry import Box, Capsule, Cylinder, Ellipsoid, Sphere

    if isinstance(shape, Sphere):
        return float(shape.radius())
    if isinstance(shape, Ellipsoid):
        return float(max(shape.a(), shape.b(), shape.c()))
    if isinstance(shape, Capsule):
        return float(shape.radius() + 0.5 * shape.length())
    if isinstance(shape, Cylinder):
        return float(np.hypot(shape.radius(), 0.5 * shape.length()))
    if isinstance(shape, Box):
        return float(0.5 * np.linalg.norm([shape.width(), shape.depth(), shape.height()]))
    return math.inf


class ClearanceMonitor(LeafSystem):
    """Signed distance from every obstacle to the robots, the tray and the cup.

    Input ``query_object`` (from SceneGraph). Output ``clearance`` (n_obstacles): for obstacle i the
    smallest signed distance between its ellipsoid and any plant collision geometry in
    ``body_geometry_ids`` (negative = penetration). Obstacles that are absent (parked) come out large.
    Output ``closest_body`` (n_obstacles): the index into ``body_geometry_ids`` of that closest
    geometry (-1 for an absent obstacle); ``body_names`` names them for the metrics. Both outputs
    come from one cache entry (one evaluation per query object).
    Pair queries are used because contact between obstacles and the plant is filtered out.

    Cost: for each obstacle the geometries are visited in the order of a lower bound on their
    distance (centre distance minus both bounding-sphere radii, valid for penetration too) and the
    exact pair query stops once that bound reaches the best distance found: the same minimum as
    querying every pair, with a handful of pair queries instead of all of them. The output is only
    evaluated when something reads it (the 100 Hz logger).
    """

    def __init__(self, obstacle_geometry_ids: Sequence, body_geometry_ids: Sequence, max_distance: float = 10.0,
                 inspector=None, body_names: Sequence[str] | None = None):
        """``inspector`` (a SceneGraphInspector) gives the geometries' shapes for the pre-reject; the
        shapes are otherwise read from the query object's inspector at the first evaluation.
        ``body_names``: one name per body geometry (default ``geometry k``)."""
        super().__init__()
        self._obstacles = list(obstacle_geometry_ids)
        self._bodies = list(body_geometry_ids)
        if body_names is None:
            body_names = [f"geometry {k}" for k in range(len(self._bodies))]
        if len(body_names) != len(self._bodies):
            raise ValueError(f"ClearanceMonitor: {len(body_names)} body_names for {len(self._bodies)} geometries")
        self.body_names = list(body_names)
        self._max = max_distance
        self._r_obs = self._r_bodies = None
        if inspector is not None:
            self._set_radii(inspector)
        port = self.DeclareAbstractInputPort("query_object", AbstractValue.Make(QueryObject()))
        n = len(self._obstacles)
        self._cache = self.DeclareCacheEntry(
            "clearance_and_closest_body",
            ValueProducer(allocate=AbstractValue.Make(np.zeros((2, n))).Clone, calc=self._calc_cache),
            {port.ticket()})
        self.DeclareVectorOutputPort("clearance", n, self._calc_clearance,
                                     prerequisites_of_calc={self._cache.ticket()})
        self.DeclareVectorOutputPort("closest_body", n, self._calc_closest,
                                     prerequisites_of_calc={self._cache.ticket()})

    def _set_radii(self, inspector) -> None:
        self._r_obs = np.array([bounding_radius(inspector.GetShape(g)) for g in self._obstacles])
        self._r_bodies = np.array([bounding_radius(inspector.GetShape(g)) for g in self._bodies])

    def _calc_clearance(self, context, output):
        output.SetFromVector(self._cache.Eval(context)[0])

    def _calc_closest(self, context, output):
        output.SetFromVector(self._cache.Eval(context)[1])

    def _calc_cache(self, context, value):
        result = np.empty((2, len(self._obstacles)))
        result[0] = self._max
        result[1] = -1.0
        self._calc(context, result[0], result[1])
        value.set_value(result)

    def _calc(self, context, out, closest):
        query = self.get_input_port(0).Eval(context)
        if not self._obstacles:
            return
        if self._r_obs is None:
            self._set_radii(query.inspector())
        p_bodies = np.array([query.GetPoseInWorld(g).translation() for g in self._bodies]).reshape(-1, 3)
        for i, g_obs in enumerate(self._obstacles):
            p_obs = query.GetPoseInWorld(g_obs).translation()
            if p_obs[2] < -50.0:  # parked: not in the scene yet
                continue
            lower = np.linalg.norm(p_bodies - p_obs, axis=1) - self._r_bodies - self._r_obs[i]
            best = self._max
            for k in np.argsort(lower, kind="stable"):
                if not lower[k] < best:  # every later pair is at least this far: none can be closer
                    break
                d = query.ComputeSignedDistancePairClosestPoints(g_obs, self._bodies[k]).distance
                if d < best:
                    best = d
                    closest[i] = k
            out[i] = best


def plant_proximity_geometries(plant, scene_graph_inspector, model_instances) -> list:
    """Every proximity-role geometry of the given model instances' bodies."""
    ids = []
    for instance in model_instances:
        for body_index in plant.GetBodyIndices(instance):
            for g in plant.GetCollisionGeometriesForBody(plant.get_body(body_index)):
                if scene_graph_inspector.GetProximityProperties(g) is not None:
                    ids.append(g)
    return ids


def geometry_body_names(plant, scene_graph_inspector, geometry_ids) -> list[str]:
    """``model/body`` of each geometry's plant body (e.g. ``left_panda/panda_link5``, ``tray/tray``)."""
    names = []
    for g in geometry_ids:
        body = plant.GetBodyFromFrameId(scene_graph_inspector.GetFrameId(g))
        names.append(f"{plant.GetModelInstanceName(body.model_instance())}/{body.name()}")
    return names


def all_proximity_geometries(scene_graph_inspector, exclude: Sequence = ()) -> list:
    excluded = set(exclude)
    return [g for g in scene_graph_inspector.GetAllGeometryIds(Role.kProximity) if g not in excluded]


class ContactMonitor(LeafSystem):
    """Whole-body contact with the obstacles, checked at every plant step (``period``, 1 ms).

    Inputs: ``query_object`` (SceneGraph), ``obstacles`` (the true obstacle list, 10 per obstacle:
    centre, radii, velocity, valid) and ``plant_state`` (the plant's positions first; only they are
    read). Each periodic discrete update keeps, in this system's own discrete state:

    * for each obstacle the running minimum over time of the signed distance between its ellipsoid
      and any geometry in ``body_geometry_ids`` (negative = penetration), the geometry and the time;
    * for each body geometry its deepest penetration so far (0 while it never touched);
    * the first contact (signed distance ≤ 0): time, body geometry, obstacle, the velocity of the
      body's witness point toward the obstacle's centre and the obstacle's velocity toward the body
      (finite differences of the plant positions over the step, so kinematic mode gets them too).

    Cost: a prefilter (the signed distance between the obstacle's bounding ball and a capsule that
    encloses the body geometry, a lower bound on the pair's signed distance, valid for penetration
    too) keeps the pairs that could be closer than ``max(running minimum, 0)``; only those get an
    exact pair query. A pair that is not queried can neither lower the minimum nor touch, so the
    minimum (below TRACK_DISTANCE) and every body's deepest penetration are exact (a pair is queried
    while it could lower its obstacle's minimum below TRACK_DISTANCE, deepen its body's penetration
    or be that body's first touch). A pair whose bound exceeds that threshold by s is next
    looked at after s / MAX_SPEED (nothing here moves that fast), and a body geometry's pose is only
    read on a step where one of its pairs is looked at. Pair queries are needed because
    contact between the obstacles and the plant is filtered out. A pair query below the lower bound
    is degenerate (see :meth:`_recheck`).
    """

    # Layout of the scalar part of the state (after the per-obstacle and per-body blocks).
    FIRST_TIME, FIRST_BODY, FIRST_OBSTACLE, FIRST_BODY_SPEED, FIRST_OBSTACLE_SPEED = range(5)
    N_SCALARS = 5
    # Bound on how fast any body geometry and obstacle approach each other (m/s): a pair whose bound
    # leaves slack s above the threshold is not looked at again for s / MAX_SPEED.
    MAX_SPEED = 10.0
    # The running minimum is tracked exactly below this distance (m); a pair whose lower bound stays
    # above it is not queried, so a run that never comes this close reports no minimum of its own
    # (the station's 10 ms clearance log gives it then). Contact, far below it, is exact at every step.
    TRACK_DISTANCE = 0.05

    def __init__(self, plant, obstacle_geometry_ids: Sequence, body_geometry_ids: Sequence, period: float,
                 plant_state_size: int, body_names: Sequence[str] | None = None, max_distance: float = 10.0,
                 inspector=None):
        super().__init__()
        self._plant = plant
        self._plant_context = plant.CreateDefaultContext()
        self._obstacles = list(obstacle_geometry_ids)
        self._bodies = list(body_geometry_ids)
        self._body_index = {g: k for k, g in enumerate(self._bodies)}
        self.body_names = list(body_names) if body_names is not None else [f"geometry {k}" for k in
                                                                           range(len(self._bodies))]
        if len(self.body_names) != len(self._bodies):
            raise ValueError(f"ContactMonitor: {len(self.body_names)} body_names for {len(self._bodies)} geometries")
        self.period = float(period)
        self._max = float(max_distance)
        self._nq = plant.num_positions()
        self._r_obs = None
        if inspector is not None:
            self._set_radii(inspector)
        n_o, n_b = len(self._obstacles), len(self._bodies)
        # State: [min, closest body, time of min (n_o each), deepest per body (n_b), next check time
        # per pair (n_o x n_b), scalars, q_prev (nq)]
        self._o_min, self._o_body, self._o_time = (slice(k * n_o, (k + 1) * n_o) for k in range(3))
        self._b_deep = slice(3 * n_o, 3 * n_o + n_b)
        self._next = slice(3 * n_o + n_b, 3 * n_o + n_b + n_o * n_b)
        self._s0 = self._next.stop
        self._q_prev = slice(self._s0 + self.N_SCALARS, self._s0 + self.N_SCALARS + self._nq)
        x0 = np.zeros(self._q_prev.stop)
        x0[self._o_min] = self._max
        x0[self._o_body] = -1.0
        x0[self._o_time] = -1.0
        x0[self._s0 + self.FIRST_TIME] = -1.0
        x0[self._s0 + self.FIRST_BODY] = -1.0
        x0[self._s0 + self.FIRST_OBSTACLE] = -1.0
        x0[self._s0 + self.FIRST_BODY_SPEED] = math.nan
        x0[self._s0 + self.FIRST_OBSTACLE_SPEED] = math.nan
        x0[self._q_prev] = plant.GetPositions(self._plant_context)
        self._state = self.DeclareDiscreteState(x0)
        self.DeclareAbstractInputPort("query_object", AbstractValue.Make(QueryObject()))
        self.DeclareVectorInputPort("obstacles", 10 * n_o)
        self.DeclareVectorInputPort("plant_state", int(plant_state_size))
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        self.DeclareStateOutputPort("contact_state", self._state)

    def _set_radii(self, inspector) -> None:
        from pydrake.geometry import Capsule, Cylinder

        self._r_obs = np.array([bounding_radius(inspector.GetShape(g)) for g in self._obstacles])
        # each body geometry inside a capsule about its frame's z axis: (half length, radius)
        self._half = np.zeros(len(self._bodies))
        self._r_bodies = np.zeros(len(self._bodies))
        for k, g in enumerate(self._bodies):
            shape = inspector.GetShape(g)
            if isinstance(shape, (Capsule, Cylinder)):
                self._half[k], self._r_bodies[k] = 0.5 * shape.length(), shape.radius()
            else:
                self._r_bodies[k] = bounding_radius(shape)

    def _lower_bounds(self, p_obs, r_obs, p_bodies, z_bodies, cols):
        """(n_obs, len(cols)) lower bounds on the signed distance of body geometries ``cols`` to each
        obstacle inside the ball (p_obs (n_obs, 3), r_obs (n_obs,)): the ball's signed distance to
        the geometry's enclosing capsule (centre p_bodies, axis z_bodies, one row per entry of cols)."""
        half, radius = self._half[cols], self._r_bodies[cols]
        d = np.asarray(p_obs)[:, None, :] - p_bodies[None]
        s = np.clip(np.einsum("ijk,jk->ij", d, z_bodies), -half, half)
        return (np.linalg.norm(d - s[:, :, None] * z_bodies[None], axis=2) - radius[None]
                - np.asarray(r_obs)[:, None])

    def _update(self, context, discrete_state):
        x = discrete_state.get_mutable_vector(0).get_mutable_value()
        q = self.get_input_port(2).Eval(context)[:self._nq]
        if self._obstacles:
            self._check(context, x, q)
        x[self._q_prev] = q

    def _check(self, context, x, q):
        t = context.get_time()
        obs = np.asarray(self.get_input_port(1).Eval(context)).reshape(-1, 10)
        s0 = self._s0
        present = obs[:, 9] > 0.5
        if not present.any():
            return
        next_check = x[self._next].reshape(len(self._obstacles), len(self._bodies))
        due = (t >= next_check - 1e-9) & present[:, None]  # the pairs that could be near enough now
        if not due.any():
            return
        query = self.get_input_port(0).Eval(context)  # the geometry is only read on a step that needs it
        if self._r_obs is None:
            self._set_radii(query.inspector())
        cols = np.flatnonzero(due.any(axis=0))
        X = np.array([query.GetPoseInWorld(self._bodies[k]).GetAsMatrix34() for k in cols]).reshape(-1, 3, 4)
        rows = np.flatnonzero(due.any(axis=1))
        # lower bounds on those pairs' signed distances (valid for penetration too)
        lower = self._lower_bounds(obs[rows, 0:3], self._r_obs[rows], X[:, :, 3], X[:, :, 2], cols)
        # a pair matters while it could lower its obstacle's minimum, deepen its body's deepest
        # penetration, or be that body's first touch (deepest 0 until it touches)
        tracked = np.minimum(x[self._o_min][rows], self.TRACK_DISTANCE)
        slack = lower - np.maximum(tracked[:, None], x[self._b_deep][cols][None, :])
        # a pair with slack s cannot come within the threshold before s / MAX_SPEED
        n_b = len(self._bodies)
        index = self._next.start + rows[:, None] * n_b + cols[None, :]
        far = slack > 0.0
        x[index[far]] = t + slack[far] / self.MAX_SPEED
        for r, c in zip(*np.nonzero(~far)):
            i, k = int(rows[r]), int(cols[c])
            g_obs, p_obs = self._obstacles[i], obs[i, 0:3]
            result = query.ComputeSignedDistancePairClosestPoints(g_obs, self._bodies[k])
            d = result.distance
            if d < lower[r, c] - 1e-9:  # impossible: a degenerate query (exactly touching pairs)
                d = self._recheck(query, g_obs, self._bodies[k], lower[r, c])
            if d < x[self._o_min.start + i]:
                x[self._o_min.start + i] = d
                x[self._o_body.start + i] = k
                x[self._o_time.start + i] = t
            if d <= 0.0:
                if d < x[self._b_deep.start + k]:
                    x[self._b_deep.start + k] = d
                if x[s0 + self.FIRST_TIME] < 0.0:
                    x[s0 + self.FIRST_TIME] = t
                    x[s0 + self.FIRST_BODY] = k
                    x[s0 + self.FIRST_OBSTACLE] = i
                    v_body, v_obs = self._approach_speeds(query, k, result.p_BCb, p_obs, obs[i, 6:9],
                                                          x[self._q_prev], q)
                    x[s0 + self.FIRST_BODY_SPEED] = v_body
                    x[s0 + self.FIRST_OBSTACLE_SPEED] = v_obs

    @staticmethod
    def _recheck(query, g_obs, g_body, lower: float) -> float:
        """A pair's signed distance when the first query returned less than the bounding-sphere
        lower bound (Drake's ellipsoid query gives -1 for some exactly touching pairs): the query
        in the other order, else touching (0) where the bound allows contact, else the bound."""
        d = query.ComputeSignedDistancePairClosestPoints(g_body, g_obs).distance
        if d >= lower - 1e-9:
            return d
        return 0.0 if lower <= 0.0 else lower

    def _approach_speeds(self, query, k, p_GB, p_obs, v_obs, q_prev, q):
        """(body speed toward the obstacle, obstacle speed toward the body) in m/s at first contact:
        the witness point on body geometry k (``p_GB`` in its frame) moved over the last step, the
        direction from it to the obstacle's centre."""
        from pydrake.math import RigidTransform

        inspector = query.inspector()
        g = self._bodies[k]
        body = self._plant.GetBodyFromFrameId(inspector.GetFrameId(g))
        X_BG = inspector.GetPoseInFrame(g)
        p_BQ = RigidTransform(X_BG).multiply(np.asarray(p_GB))
        self._plant.SetPositions(self._plant_context, q_prev)
        p_before = self._plant.EvalBodyPoseInWorld(self._plant_context, body).multiply(p_BQ)
        self._plant.SetPositions(self._plant_context, q)
        p_now = self._plant.EvalBodyPoseInWorld(self._plant_context, body).multiply(p_BQ)
        u = np.asarray(p_obs) - p_now
        norm = np.linalg.norm(u)
        if norm < 1e-12:
            return math.nan, math.nan
        u /= norm
        v_point = (p_now - p_before) / self.period
        return float(v_point @ u), float(-np.asarray(v_obs) @ u)

    def record(self, context) -> dict:
        """The per-step record from this system's state: ``min_clearance_m`` (None without
        obstacles, or when nothing came within TRACK_DISTANCE), ``min_clearance_body``, ``min_clearance_time_s``, ``contacts`` ({body name:
        deepest penetration, m ≤ 0}, deepest first) and ``first_contact`` (None, or time, body, obstacle and the two approach speeds)."""
        x = context.get_discrete_state(self._state).get_value()
        s0 = self._s0
        out = {"min_clearance_m": None, "min_clearance_body": None, "min_clearance_time_s": None,
               "contacts": {}, "first_contact": None}
        if not self._obstacles or np.all(x[self._o_body] < 0):
            return out
        i = int(np.argmin(x[self._o_min]))
        if x[self._o_min][i] >= self.TRACK_DISTANCE:  # nothing came within the tracked distance
            return out
        out["min_clearance_m"] = float(x[self._o_min][i])
        k = int(x[self._o_body][i])
        out["min_clearance_body"] = self.body_names[k] if k >= 0 else None
        out["min_clearance_time_s"] = float(x[self._o_time][i])
        deep = x[self._b_deep]
        contacts = {}
        for k in np.flatnonzero(deep < 0.0):
            name = self.body_names[k]
            contacts[name] = min(contacts.get(name, 0.0), float(deep[k]))
        # a body touching at exactly 0 counts too
        for i in range(len(self._obstacles)):
            if x[self._o_min][i] <= 0.0 and x[self._o_body][i] >= 0:
                name = self.body_names[int(x[self._o_body][i])]
                contacts.setdefault(name, float(x[self._o_min][i]))
        out["contacts"] = dict(sorted(contacts.items(), key=lambda kv: kv[1]))
        if x[s0 + self.FIRST_TIME] >= 0.0:
            b = int(x[s0 + self.FIRST_BODY])
            out["first_contact"] = {
                "time_s": float(x[s0 + self.FIRST_TIME]), "body": self.body_names[b],
                "obstacle": int(x[s0 + self.FIRST_OBSTACLE]),
                "body_speed_toward_obstacle_mps": _finite_or_none(x[s0 + self.FIRST_BODY_SPEED]),
                "obstacle_speed_toward_body_mps": _finite_or_none(x[s0 + self.FIRST_OBSTACLE_SPEED])}
        return out


def _finite_or_none(v):
    return float(v) if math.isfinite(v) else None


class CommandLimitMonitor(LeafSystem):
    """The commanded joint velocity, acceleration and jerk against limits, at every control step.

    Input ``commanded_positions`` (n joints: the controller's commanded q). A periodic discrete update
    every ``period`` samples it and forms backward finite differences: velocity from 2 samples,
    acceleration from 3, jerk from 4. For each of the three it keeps in its discrete state the peak
    over time and joints of |value| / limit and the number of steps over the limit (ratio above
    ``1 + RTOL``: a command exactly at a limit is inside it despite round-off).
    """

    RTOL = 1e-6
    NAMES = ("velocity", "acceleration", "jerk")

    def __init__(self, period: float, qd_max, qdd_max, qddd_max):
        super().__init__()
        self.period = float(period)
        self._limits = [np.asarray(a, float) for a in (qd_max, qdd_max, qddd_max)]
        n = self._limits[0].size
        if any(a.size != n for a in self._limits) or np.any(np.concatenate(self._limits) <= 0):
            raise ValueError("CommandLimitMonitor: the three limits need one positive value per joint")
        self.n = n
        self._inverse_limits = 1.0 / np.array(self._limits)
        self._needs = np.array([1.0, 2.0, 3.0])  # earlier samples each difference needs
        # State: [q_prev, qd_prev, qdd_prev (n each), samples, peak ratio (3), steps over (3)]
        self._state = self.DeclareDiscreteState(np.zeros(3 * n + 7))
        self.DeclareVectorInputPort("commanded_positions", n)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._update)
        self.DeclareForcedDiscreteUpdateEvent(self._update)  # one step on demand (tests)
        self.DeclareStateOutputPort("limit_state", self._state)

    def _update(self, context, discrete_state):
        n, dt = self.n, self.period
        x = discrete_state.get_mutable_vector(0).get_mutable_value()
        q = self.get_input_port(0).Eval(context)
        samples = x[3 * n]
        qd = (q - x[:n]) / dt
        qdd = (qd - x[n:2 * n]) / dt
        d = np.array([qd, qdd, (qdd - x[2 * n:3 * n]) / dt])
        ratio = np.max(np.abs(d) * self._inverse_limits, axis=1)
        ratio[self._needs > samples] = 0.0  # velocity from 2 samples, acceleration 3, jerk 4
        x[3 * n + 1:3 * n + 4] = np.maximum(x[3 * n + 1:3 * n + 4], ratio)
        x[3 * n + 4:3 * n + 7] += ratio > 1.0 + self.RTOL
        x[:n] = q
        if samples >= 1:
            x[n:2 * n] = qd
            if samples >= 2:
                x[2 * n:3 * n] = qdd
        x[3 * n] = samples + 1

    def record(self, context) -> dict:
        """{velocity|acceleration|jerk: {peak_ratio, over_s}} from this system's state."""
        n = self.n
        x = context.get_discrete_state(self._state).get_value()
        return {name: {"peak_ratio": float(x[3 * n + 1 + j]), "over_s": float(x[3 * n + 4 + j]) * self.period}
                for j, name in enumerate(self.NAMES)}
