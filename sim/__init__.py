"""Offline closed-loop scenario runner: controllers against the plant, no networking.

It is the only place that joins the plant (``dynamics``) and the autopilot's
pure control and estimation code in one process; neither the SITL nor the
autopilot process imports it.
"""
