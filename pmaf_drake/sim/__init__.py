"""Drivers of the core without the whole station: each runs one part of the task on its own.

``point_mass`` (the planner alone on a point mass: paper Table IV), ``kinematic_loop`` (the CoSTP
controller stepped in numpy, commanded joints = robot), ``landing_harness`` / ``landing_bench`` /
``landing_study`` (SLAC on the dual-arm plant with a small stand-in controller: paper §X-C), and
``camera_scene`` (the camera and the obstacle estimator on a scene without robots).
"""
