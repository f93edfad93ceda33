"""Run-time helpers shared by the SITL and autopilot processes (timing, process signals)."""
