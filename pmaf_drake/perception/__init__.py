"""Obstacle perception: ArUco markers on the obstacles, a simulated calibrated camera, detection and
constant-velocity tracking.

Modules: ``config`` (PerceptionConfig), ``markers`` (textures, plates, placements), ``camera``
(RgbdSensor set-up, frustum drawing), ``aruco`` (detection, marker pose, centre measurement),
``kalman`` (per-obstacle constant-velocity filters), ``metrics``, ``scene`` (a small stand-alone
camera scene for tests and benchmarks). The Drake systems are in ``pmaf_drake.systems.perception``.
Only ``config`` is imported eagerly (the scenario needs it); the rest is numpy/OpenCV or imports
pydrake lazily.
"""
