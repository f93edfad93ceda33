"""The MAVLink contract shared by the autopilot, the SITL and the ground CLI.

One place for what crosses the wire: frame conversions (ENU/FLU inside,
NED/FRD on the wire), geodesy around home, mission items, ports, mode numbers
and message choices.
"""
