"""See a flight: a 3-D view (Rerun) and an animation (matplotlib) of the vehicle, rotors, cable and load.

:mod:`flightview.scene` computes the geometry (shared), :mod:`flightview.rerun_view`
records or streams it to Rerun (the optional ``[view]`` extra), :mod:`flightview.animate`
renders a GIF or MP4 without a display, and :mod:`flightview.sources` recovers the
DGPS fixes and text events of a log.
"""
