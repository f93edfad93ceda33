# tiltrotor-sitl mission (format: see ground/missionfile.py). Altitudes in m:
# relative to home for GLOBAL_RELATIVE_ALT, AMSL for home and GLOBAL.
format: tiltrotor-mission
version: 1
description: lawn-mower survey of 20 m x 10 m at 10 m, 1 m/s, 5 s hold at the first waypoint, then RTL
home: {lat: -19.869, lon: -43.965, alt: 800.0}
cruise_speed: 1.0
hover_speed: 1.0
items:
- {command: CHANGE_SPEED, speed: 1.0}
- {command: WAYPOINT, lat: -19.869, lon: -43.965, alt: 10.0, frame: GLOBAL_RELATIVE_ALT, hold: 5.0, accept_radius: 0.5}
- {command: WAYPOINT, lat: -19.869, lon: -43.9648091, alt: 10.0, frame: GLOBAL_RELATIVE_ALT, hold: 0.0, accept_radius: 0.5}
- {command: WAYPOINT, lat: -19.8689819, lon: -43.9648091, alt: 10.0, frame: GLOBAL_RELATIVE_ALT, hold: 0.0, accept_radius: 0.5}
- {command: WAYPOINT, lat: -19.8689819, lon: -43.965, alt: 10.0, frame: GLOBAL_RELATIVE_ALT, hold: 0.0, accept_radius: 0.5}
- {command: WAYPOINT, lat: -19.8689639, lon: -43.965, alt: 10.0, frame: GLOBAL_RELATIVE_ALT, hold: 0.0, accept_radius: 0.5}
- {command: WAYPOINT, lat: -19.8689639, lon: -43.9648091, alt: 10.0, frame: GLOBAL_RELATIVE_ALT, hold: 0.0, accept_radius: 0.5}
- {command: WAYPOINT, lat: -19.8689458, lon: -43.9648091, alt: 10.0, frame: GLOBAL_RELATIVE_ALT, hold: 0.0, accept_radius: 0.5}
- {command: WAYPOINT, lat: -19.8689458, lon: -43.965, alt: 10.0, frame: GLOBAL_RELATIVE_ALT, hold: 0.0, accept_radius: 0.5}
- {command: WAYPOINT, lat: -19.8689277, lon: -43.965, alt: 10.0, frame: GLOBAL_RELATIVE_ALT, hold: 0.0, accept_radius: 0.5}
- {command: WAYPOINT, lat: -19.8689277, lon: -43.9648091, alt: 10.0, frame: GLOBAL_RELATIVE_ALT, hold: 0.0, accept_radius: 0.5}
- {command: WAYPOINT, lat: -19.8689097, lon: -43.9648091, alt: 10.0, frame: GLOBAL_RELATIVE_ALT, hold: 0.0, accept_radius: 0.5}
- {command: WAYPOINT, lat: -19.8689097, lon: -43.965, alt: 10.0, frame: GLOBAL_RELATIVE_ALT, hold: 0.0, accept_radius: 0.5}
- {command: RETURN_TO_LAUNCH}
