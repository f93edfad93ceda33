# tiltrotor-sitl mission (format: see ground/missionfile.py). Altitudes in m:
# relative to home for GLOBAL_RELATIVE_ALT, AMSL for home and GLOBAL.
format: tiltrotor-mission
version: 1
description: 'thesis 4.4.1: 2.5 m square at 10 m, 0.5 m/s (2.5 m in 5 s)'
home: {lat: -19.869, lon: -43.965, alt: 800.0}
cruise_speed: 0.5
hover_speed: 0.5
items:
- {command: CHANGE_SPEED, speed: 0.5}
- {command: WAYPOINT, lat: -19.869, lon: -43.965, alt: 10.0, frame: GLOBAL_RELATIVE_ALT, hold: 0.0, accept_radius: 0.2}
- {command: WAYPOINT, lat: -19.869, lon: -43.9649761, alt: 10.0, frame: GLOBAL_RELATIVE_ALT, hold: 0.0, accept_radius: 0.2}
- {command: WAYPOINT, lat: -19.8689774, lon: -43.9649761, alt: 10.0, frame: GLOBAL_RELATIVE_ALT, hold: 0.0, accept_radius: 0.2}
- {command: WAYPOINT, lat: -19.8689774, lon: -43.965, alt: 10.0, frame: GLOBAL_RELATIVE_ALT, hold: 0.0, accept_radius: 0.2}
- {command: WAYPOINT, lat: -19.869, lon: -43.965, alt: 10.0, frame: GLOBAL_RELATIVE_ALT, hold: 0.0, accept_radius: 0.2}
