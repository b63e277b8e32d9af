"""What a monitoring device reports, and how a monitor is scored against the truth.

``device``: a station's own records from its counts (interval values, transients, alarm
levels with hysteresis, state of health and the calibration self-test), the records
``railvib_site``, the instruments nodes, SeedLink and MQTT deliver; ``score``: a
monitor's detections against the site's ground truth (precision, recall, onset errors,
reports).
"""

from railvib_ros.util.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    "MonitorSpec": "device",
    "zero_crossing_frequency": "device",
    "interval_values": "device",
    "LevelSegmenter": "device",
    "AlarmState": "device",
    "KbfStream": "device",
    "IntervalRecord": "device",
    "TransientRecord": "device",
    "AlarmRecord": "device",
    "SohRecord": "device",
    "SelfTest": "device",
    "self_test": "device",
    "fit_step_response": "device",
    "DeviceMonitor": "device",
    "supply_voltage": "device",
    "temperature": "device",
    "StationDevice": "device",
    "site_device_records": "device",
    "TOLERANCES": "score",
    "DEFAULT_TOLERANCE": "score",
    "Label": "score",
    "KindScore": "score",
    "ScoreError": "score",
    "read_truth": "score",
    "read_detections": "score",
    "match": "score",
    "score": "score",
    "write_report": "score",
    "baseline_trains": "score",
    "baseline_wheel_flats": "score",
    "timetable": "score",
    "baseline_health": "score",
    "baseline": "score",
    "BASELINE_KINDS": "score",
    "write_detections": "score",
    "SCORE_COLUMNS": "score",
    "main": "score",
})
