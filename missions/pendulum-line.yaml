# tiltrotor-sitl mission (format: see ground/missionfile.py). Altitudes in m:
# relative to home for GLOBAL_RELATIVE_ALT, AMSL for home and GLOBAL.
format: tiltrotor-mission
version: 1
description: line from the start point (home, 10 m) +3 m in x, y, z at 0.05 m/s per axis (0.0866 m/s along the line)
home: {lat: -19.869, lon: -43.965, alt: 800.0}
cruise_speed: 0.08660254037844387
hover_speed: 0.08660254037844387
items:
- {command: CHANGE_SPEED, speed: 0.08660254037844387}
- {command: WAYPOINT, lat: -19.8689729, lon: -43.9649714, alt: 13.0, frame: GLOBAL_RELATIVE_ALT, hold: 0.0, accept_radius: 0.2}
