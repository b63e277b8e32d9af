"""A continuous monitoring site: traffic over the track, the world's ground motion, its records.

``traffic``: the trains (a timetable or a seeded generator) and each train's scenario;
``world``: the site's ground velocity block by block (every train's response plus the site
noise, ``SiteWorld``), each station's recorder (``StationRecorder``) and the whole site
offline (``run_site``: what ``railvib_site`` writes).
"""

from railvib_ros.util.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    "Train": "traffic",
    "trains": "traffic",
    "record_seconds": "traffic",
    "train_scenario": "traffic",
    "site_laps": "traffic",
    "SiteChannel": "world",
    "SiteRecord": "world",
    "SiteBlock": "world",
    "SiteStream": "world",
    "site_channels": "world",
    "site_faults": "world",
    "orientation": "world",
    "triaxial_frames": "world",
    "run_site": "world",
    "compute_train_in_worker": "world",
    "SiteWorld": "world",
    "StationRecorder": "world",
    "station_channels": "world",
    "train_velocity": "world",
    "train_forces": "world",
    "iso_time": "world",
    "main": "world",
    "RAMP_SECONDS": "world",
    "TrainTruth": "world",
})
