"""Figures of a run, drawn with matplotlib from logged arrays.

``full_run`` (path, clearance and the controller's figures of one run), ``planner`` (point-mass
paths, routes), ``controller`` (task priorities Fig. 7, pose errors Fig. 15, joints Fig. 16),
``landing`` (the landing's force, tilt and mode).
"""
