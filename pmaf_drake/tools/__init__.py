"""Offline analyses of a scene, run from the command line (``python -m pmaf_drake.tools.NAME``).

``feasibility`` (is there a contact-free route for the carried body?), ``whole_body`` (can the whole
robot carry it along such a route?), ``controller_route`` (a route that the scene's own controller
carries contact-free), ``reach_map`` (regenerates the shipped reach maps); ``browser`` (screenshots
of Meshcat pages in headless Chromium, for ``python -m pmaf_drake.pictures`` and the tests).
"""
