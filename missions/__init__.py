"""The shipped missions (``*.plan``, ``*.waypoints``, ``*.yaml``), installed as package data.

:func:`configuration.data_path` finds ``missions/square.plan`` from any directory.
"""
