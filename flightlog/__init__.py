"""Flight logs shared by the offline runner, the SITL process and the ground CLI.

:mod:`flightlog.log` reads and writes logs (CSV, NPZ, MAVLink ``.tlog``);
:mod:`flightlog.plot` draws one flight on a single PNG. The package depends on
``dynamics.kinematics`` (column names), numpy, matplotlib and pymavlink only.
"""

from .log import (CSV_COLUMNS, DEFAULT_SERVO_RANGES, EST_DIST_COLUMNS, EST_POS_COLUMNS, STATE_COLUMNS,
                  TLOG_NAMED_VALUES, CsvLogWriter, FlightLog, FlightLogError, from_tlog, read_csv, read_log,
                  read_npz)


def plot_flight(log, path, title=None):
    """Draw ``log`` to the PNG ``path``; see :func:`flightlog.plot.plot_flight` (imports matplotlib lazily)."""
    from .plot import plot_flight as _plot
    return _plot(log, path, title=title)


__all__ = ["FlightLog", "FlightLogError", "CsvLogWriter", "read_csv", "read_npz", "read_log", "from_tlog",
           "plot_flight", "CSV_COLUMNS", "EST_POS_COLUMNS", "EST_DIST_COLUMNS", "STATE_COLUMNS",
           "DEFAULT_SERVO_RANGES", "TLOG_NAMED_VALUES"]
