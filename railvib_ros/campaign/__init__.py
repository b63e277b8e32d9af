"""Campaigns: many scenarios from one spec, run in parallel, results in one table.

``items``: the spec (a base scenario and its sweeps), its expansion into items with their
digests, and one item's prediction (``run_item``, a pure function); ``runner``: the run
over a Dask cluster (local or a scheduler), resumable, into items.parquet and the bands,
events and velocity records.
"""

from railvib_ros.util.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    "CampaignSpec": "items",
    "Item": "items",
    "SpecError": "items",
    "load_spec": "items",
    "expand": "items",
    "geometry_key": "items",
    "warm_geometry": "items",
    "run_item": "items",
    "write_item": "items",
    "read_item": "items",
    "item_path": "items",
    "records_path": "items",
    "write_tables": "items",
    "write_campaign_yaml": "items",
    "EVENT_COLUMNS": "items",
    "ASSESSMENT_FIELDS": "items",
    "main": "runner",
    "run_campaign": "runner",
    "local_cluster": "runner",
    "WORKER_CONFIG": "runner",
})
