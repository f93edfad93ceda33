"""The parameter files (``*.yaml``, ``scenarios/*.yaml``), shipped as package data.

Nothing to import: :data:`dynamics.config.PARAMS_DIR` is this folder, in the work
tree and in an installed wheel alike. Schema: :mod:`configuration.schema`.
"""
