"""The vehicle/track interaction model: the time domain of the hybrid model.

A vehicle (``vehicle``: masses, suspensions, consists) runs over a ballasted track on a
circle of bays (``fe``: finite elements of rails, pads, sleepers and support, and their
damped modal model; ``_kernels``: the time-stepping loop, numba with a numpy twin),
excited by rail unevenness (``unevenness``) and wheel/track defects (``defects``). The
track's parameters are in ``params``, the straight track the circle stands for in
``layout``; ``model`` runs it (``simulate``) and returns a ``result`` with the forces under
every sleeper.
"""

from railvib_ros.util.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    "VehicleParams": "vehicle",
    "WHEEL_RADIUS_RANGE": "vehicle",
    "hertz_stiffness_scaled": "vehicle",
    "Mesh": "fe",
    "ModalModel": "fe",
    "element_matrices": "fe",
    "assemble": "fe",
    "track_modes": "fe",
    "state_modes": "fe",
    "modal_dense": "fe",
    "bay_matrices": "fe",
    "modal_cyclic": "fe",
    "modal_model": "fe",
    "sleeper_forces": "fe",
    "Unevenness": "unevenness",
    "ISO_3095_LIMIT": "unevenness",
    "DEFAULT_WAVELENGTHS": "unevenness",
    "SPECTRA": "unevenness",
    "default_levels": "unevenness",
    "iso3095_levels": "unevenness",
    "WheelFlat": "defects",
    "RailDip": "defects",
    "RailJoint": "defects",
    "VoidedSleeper": "defects",
    "Event": "defects",
    "KINDS": "defects",
    "check_defects": "defects",
    "wheel_depths": "defects",
    "passages": "defects",
    "impact_events": "defects",
    "describe": "defects",
    "DEFAULT_WHEEL_RADIUS": "defects",
    "JOINT_RAMP": "defects",
    "MARGIN_SECONDS": "defects",
    "TrackParams": "params",
    "DEFAULT_PAD_ROTATIONAL_STIFFNESS": "params",
    "boef_deflection": "params",
    "straight_sleeper_x": "layout",
    "laps_for": "layout",
    "TrackResult": "result",
    "simulate": "model",
    "excitation_arguments": "model",
})
