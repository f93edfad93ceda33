"""Experiment campaigns: Monte Carlo and parameter studies of the offline runner, locally or on a cluster.

A campaign file (``params/campaigns/*.yaml``, :mod:`campaign.spec`) names a
scenario or mission, the laws and estimators, fixed ``--set`` items and the
factors to vary; :mod:`campaign.design` expands it to flights (grid, Latin
hypercube or random points, seeds per point); :mod:`campaign.engines` flies
them in a local process pool or on Dask distributed; :mod:`campaign.run`
journals one row per flight and writes the table (:mod:`campaign.table`);
:mod:`campaign.report` plots it. See docs/campaigns.md.
"""

from .design import FlightSpec, design_points, flights, validate
from .engines import ENGINES, DaskEngine, LocalPool, make_engine, run_flight
from .run import CampaignRun, run_campaign
from .spec import Campaign, Factor, campaign_names, load_campaign
from .table import code_version, read_table

__all__ = ["Campaign", "Factor", "FlightSpec", "CampaignRun", "LocalPool", "DaskEngine", "ENGINES", "load_campaign",
           "campaign_names", "design_points", "flights", "validate", "make_engine", "run_flight", "run_campaign",
           "read_table", "code_version"]
