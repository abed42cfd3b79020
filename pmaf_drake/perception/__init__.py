"""Obstacle perception: ArUco markers on the obstacles, detection and constant-velocity tracking.

Modules: ``config`` (PerceptionConfig), ``markers`` (textures, plates, placements), ``aruco``
(detection, marker pose, centre measurement), ``kalman`` (per-obstacle constant-velocity filters),
``metrics`` (estimation accuracy). Plain numpy/OpenCV. The Drake side: the camera in
:mod:`pmaf_drake.systems.camera`, the systems in :mod:`pmaf_drake.systems.perception`, a small
stand-alone camera scene in :mod:`pmaf_drake.sim.camera_scene`.
"""
