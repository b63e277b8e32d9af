"""Monitoring metrics of a ground-velocity record (pure numpy, no ROS).

All functions take a velocity record ``v`` of shape ``(n_t,)`` or ``(n_t, n_receivers)``
in m/s, sampled at ``fs`` Hz, time along axis 0, and return one value per receiver.

* :func:`peak_particle_velocity` -- PPV, max |v| (m/s).
* :func:`rms_velocity` -- rms over an averaging time (the passage time): the square root of
  the record's energy divided by that time, the same mean square that the band levels use.
* :func:`running_rms` / :func:`max_running_rms` -- linear (rectangular) running rms over a
  window of ``window`` seconds (1 s by default), causal: the value at sample n is the rms of
  the ``window`` seconds ending at n, zeros assumed before the record starts.
* :func:`vibration_dose_value` -- unweighted VDV of the acceleration, (∫ a⁴ dt)^¼ in
  m s^-1.75, with a = dv/dt exact in the band (spectral derivative,
  :func:`railvib_ros.analysis.weighting.acceleration`; central differences read 8.7 % low
  at 0 m on the default case). Weighted quantities (KB, Wb VDV, ...) are in
  :mod:`railvib_ros.analysis.din4150_2` and :mod:`railvib_ros.analysis.bs6472`.
* :func:`velocity_level` -- 20 lg(v / 1e-9 m/s), dB.
"""

from collections import namedtuple

import numpy as np

#: Velocity reference for levels, m/s (architecture contract).
__all__ = ["V_REF", "peak_particle_velocity", "rms_velocity", "running_rms",
           "max_running_rms", "vibration_dose_value", "velocity_level",
           "vibration_metrics", "Metrics"]

V_REF = 1e-9

Metrics = namedtuple(
    "Metrics",
    ("peak_particle_velocity", "rms_velocity", "max_running_rms", "max_level",
     "vibration_dose_value"),
)
Metrics.__doc__ = """Metrics of one record, each (n_receivers,) or scalar for a 1-D record.

peak_particle_velocity : m/s; rms_velocity : m/s over the averaging time;
max_running_rms : m/s; max_level : dB re 1e-9 m/s of max_running_rms;
vibration_dose_value : m s^-1.75.
"""


def _record(v):
    """Return ``v`` as a float array with time on axis 0, checked finite and non-empty."""
    a = np.asarray(v, dtype=float)
    if a.ndim not in (1, 2):
        raise ValueError(f"v must be (n_t,) or (n_t, n_receivers), got shape {a.shape}")
    if a.shape[0] == 0:
        raise ValueError("v must hold at least one sample, got n_t = 0")
    if not np.all(np.isfinite(a)):
        raise ValueError("v must be finite, got NaN or inf")
    return a


def _positive(name, value):
    value = float(value)
    if not value > 0.0 or not np.isfinite(value):
        raise ValueError(f"{name} = {value!r} must be a finite number > 0")
    return value


def peak_particle_velocity(v):
    """Peak particle velocity max |v| over the record, m/s."""
    return np.max(np.abs(_record(v)), axis=0)


def rms_velocity(v, fs, averaging_time=None):
    """Rms velocity over ``averaging_time`` (s; default the record length), m/s.

    sqrt(Σ v² / fs / averaging_time): the record's energy spread over the averaging time,
    the mean square that the one-third octave band levels use (so a record padded with
    quiet samples keeps its value when ``averaging_time`` is the passage time).
    """
    a = _record(v)
    fs = _positive("fs", fs)
    t_avg = a.shape[0] / fs if averaging_time is None else _positive(
        "averaging_time", averaging_time)
    return np.sqrt(np.sum(a * a, axis=0) / fs / t_avg)


def running_rms(v, fs, window=1.0):
    """Causal linear running rms over ``window`` seconds, shape of ``v``, m/s.

    Value at sample n: sqrt(Σ_{k=n-N+1..n} v_k² / N) with N = round(window·fs) samples
    and v_k = 0 for k < 0, as a meter switched on at the start of the record would show.
    """
    a = _record(v)
    fs = _positive("fs", fs)
    n_w = max(1, int(round(_positive("window", window) * fs)))
    c = np.cumsum(a * a, axis=0)
    out = c.copy()
    out[n_w:] -= c[:-n_w]
    # cumsum differences can go a rounding error below zero
    return np.sqrt(np.maximum(out, 0.0) / n_w)


def max_running_rms(v, fs, window=1.0):
    """Maximum of :func:`running_rms` over the record, m/s (v_eff,max)."""
    return np.max(running_rms(v, fs, window), axis=0)


def vibration_dose_value(v, fs):
    """Unweighted vibration dose value (∫ a⁴ dt)^¼ of the acceleration a = dv/dt, m s^-1.75.

    The acceleration is the spectral derivative of the record
    (:func:`railvib_ros.analysis.weighting.acceleration`), exact for every frequency below fs/2;
    second-order central differences keep sin(ωΔt)/(ωΔt) of the amplitude,
    0.90 at 125 Hz and 0.64 at 250 Hz at 1 kHz.
    """
    from railvib_ros.analysis.bs6472 import vdv  # scipy.signal on first use only
    a = _record(v)
    fs = _positive("fs", fs)
    if a.shape[0] < 3:
        raise ValueError(f"v needs at least 3 samples for the acceleration, got {a.shape[0]}")
    return vdv(a, fs, weighting=None, input="velocity")


def velocity_level(v_rms):
    """Velocity level 20 lg(v_rms / 1e-9 m/s), dB; -inf for zero."""
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(np.asarray(v_rms, dtype=float) / V_REF)


def vibration_metrics(v, fs, averaging_time=None, window=1.0):
    """All metrics of a velocity record as a :data:`Metrics` record (see module doc)."""
    a = _record(v)
    mrr = max_running_rms(a, fs, window)
    return Metrics(
        peak_particle_velocity=peak_particle_velocity(a),
        rms_velocity=rms_velocity(a, fs, averaging_time),
        max_running_rms=mrr,
        max_level=velocity_level(mrr),
        vibration_dose_value=vibration_dose_value(a, fs),
    )
