"""Transducers: ground velocity in, volts out (geophones, a MEMS accelerometer, ideal).

Each sensor gives its response as a :class:`~railvib_ros.instruments.response.
PolesZerosStage` (velocity in, V out), applies it at a model rate (bilinear transform of
its poles and zeros, second-order sections) and states its self-noise as an equivalent
ground-velocity PSD. :func:`correction_sos` is the inverse: the instrument correction a
monitoring system applies to the volts. Presets from datasheets in :data:`SENSOR_PRESETS`.
Conventions: SI, e^{+iωt}, velocity positive upward (a positive voltage in the flat band).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from railvib_ros.util.checks import check_range
from .response import PolesZerosStage

__all__ = ["BOLTZMANN", "ROOM_TEMPERATURE", "G_N", "Geophone", "Accelerometer", "Ideal",
           "SENSOR_PRESETS", "sensor_preset", "correction_sos"]

BOLTZMANN = 1.380649e-23
"""Boltzmann constant, J/K (SI 2019, exact)."""
ROOM_TEMPERATURE = 293.15
"""Temperature of the thermal-noise terms, K (20 °C)."""
G_N = 9.80665
"""Standard gravity, m/s² (for accelerometer datasheets in g)."""


def _second_order_poles(f0, zeta):
    w0 = 2 * np.pi * f0
    if zeta < 1.0:
        wd = w0 * math.sqrt(1.0 - zeta * zeta)
        return (complex(-zeta * w0, wd), complex(-zeta * w0, -wd))
    r = w0 * math.sqrt(zeta * zeta - 1.0)
    return (complex(-zeta * w0 + r, 0.0), complex(-zeta * w0 - r, 0.0))


class _Sensor:
    """Shared behaviour of the transducers: response from poles/zeros, discrete filter."""

    #: SEED instrument name for StationXML
    description = "sensor"

    def poles_zeros(self):
        """Return the :class:`PolesZerosStage` of the transducer (velocity in, V out)."""
        raise NotImplementedError

    def response(self, f):
        """Return the complex response (V per m/s) at ``f`` (Hz), e^{+iωt}."""
        return self.poles_zeros().response(f)

    def sos(self, fs):
        """Second-order sections of the bilinear transform of the response at ``fs`` Hz.

        Returns None for a flat response (:class:`Ideal`): the caller scales instead.
        """
        from scipy import signal
        pz = self.poles_zeros()
        k = pz.stage_gain * pz.normalization_factor
        z, p, kd = signal.bilinear_zpk(np.array(pz.zeros), np.array(pz.poles), k, fs)
        return signal.zpk2sos(z, p, kd)

    def apply(self, v, fs, zi=None):
        """Return the sensor output (V) for ground velocity ``v`` (n, ...) m/s at ``fs`` Hz.

        ``zi``: filter state of a previous call (for streaming), or None (at rest). Returns
        ``(out, zf)``.
        """
        from scipy import signal
        sos = self.sos(fs)
        v = np.asarray(v, dtype=float)
        if zi is None:
            zi = np.zeros((sos.shape[0], 2) + v.shape[1:])
        return signal.sosfilt(sos, v, axis=0, zi=zi)

    def self_noise_psd(self, f):
        """One-sided PSD of the self-noise as equivalent ground velocity, (m/s)²/Hz."""
        return np.zeros(np.shape(f))


@dataclass(frozen=True)
class Geophone(_Sensor):
    """Moving-coil geophone: H(s) = G_eff·s²/(s² + 2ζω₀s + ω₀²), V per m/s.

    Parameters
    ----------
    natural_frequency : float, Hz
        f₀ = ω₀/2π (> 0).
    damping : float
        Open-circuit damping ζ₀ (> 0; mechanical and coil-former eddy currents).
    sensitivity : float, V/(m/s)
        Open-circuit (intrinsic) generator constant G (> 0).
    coil_resistance : float or None, Ω
        R_c; needed with ``shunt``.
    shunt : float or None, Ω
        Damping resistor R_s across the coil. With it, G_eff = G·R_s/(R_s + R_c) and
        ζ = ζ₀ + G²/(2 m ω₀ (R_c + R_s)) (the coil current's electromagnetic damping).
    mass : float or None, kg
        Moving mass m; needed with ``shunt`` (and for the suspension's thermal noise).
    normalization_frequency : float or None, Hz
        Frequency of the stated sensitivity in the response metadata; default 10·f₀, in the
        flat band.

    Notes
    -----
    Polarity: a positive (upward) ground velocity gives a positive voltage in the flat band
    (SEED convention; the StationXML dip of a vertical is −90°, "up").
    Self-noise (equivalent ground velocity): Johnson noise 4k_BT·R_out of the output
    resistance R_out = R_c‖R_s (R_c open circuit) divided by |H|², plus the suspension's
    Brownian noise, acceleration PSD 8k_BTζ₀ω₀/m, divided by ω² (when ``mass`` is given).
    """

    natural_frequency: float
    damping: float
    sensitivity: float
    coil_resistance: Optional[float] = None
    shunt: Optional[float] = None
    mass: Optional[float] = None
    normalization_frequency: Optional[float] = None
    description: str = "geophone"

    def __post_init__(self):
        """Check the parameters (ValueError naming the first one out of range)."""
        check_range("natural_frequency", self.natural_frequency, 0.0, 1.0e4, "Hz")
        check_range("damping", self.damping, 0.0, 100.0, "")
        check_range("sensitivity", self.sensitivity, 0.0, 1.0e6, "V/(m/s)")
        for name in ("coil_resistance", "shunt"):
            if getattr(self, name) is not None:
                check_range(name, getattr(self, name), 0.0, 1.0e9, "ohm")
        if self.mass is not None:
            check_range("mass", self.mass, 0.0, 100.0, "kg")
        if self.shunt is not None and (self.coil_resistance is None or self.mass is None):
            raise ValueError(f"shunt = {self.shunt} ohm needs coil_resistance and mass "
                             f"(got coil_resistance = {self.coil_resistance}, mass = "
                             f"{self.mass}); they set the shunted damping and sensitivity")
        if self.normalization_frequency is not None:
            check_range("normalization_frequency", self.normalization_frequency, 0.0, 1.0e5,
                        "Hz")

    @property
    def effective_sensitivity(self):
        """G_eff = G·R_s/(R_s + R_c), V/(m/s) (G open circuit)."""
        if self.shunt is None:
            return float(self.sensitivity)
        return self.sensitivity * self.shunt / (self.shunt + self.coil_resistance)

    @property
    def effective_damping(self):
        """ζ = ζ₀ + G²/(2 m ω₀ (R_c + R_s)) (ζ₀ open circuit)."""
        if self.shunt is None:
            return float(self.damping)
        w0 = 2 * np.pi * self.natural_frequency
        return self.damping + self.sensitivity ** 2 / (
            2 * self.mass * w0 * (self.coil_resistance + self.shunt))

    @property
    def f_norm(self):
        """Normalisation frequency of the metadata, Hz (default 10·f₀)."""
        return float(self.normalization_frequency or 10.0 * self.natural_frequency)

    def closed_form(self, f):
        """H = G_eff·s²/(s² + 2ζω₀s + ω₀²) at ``f`` Hz (the textbook form, for tests)."""
        s = 2j * np.pi * np.asarray(f, dtype=float)
        w0 = 2 * np.pi * self.natural_frequency
        return self.effective_sensitivity * s * s / (
            s * s + 2 * self.effective_damping * w0 * s + w0 * w0)

    def poles_zeros(self):
        """Return the :class:`PolesZerosStage`: two zeros at 0, the suspension's two poles."""
        poles = _second_order_poles(self.natural_frequency, self.effective_damping)
        zeros = (0j, 0j)
        sn = 2j * np.pi * self.f_norm
        a0 = 1.0 / abs(np.prod([sn - z for z in zeros]) / np.prod([sn - p for p in poles]))
        # stage gain = |H(f_norm)| so that stage_gain·A0·Π/Π = G_eff·s²/(...) exactly
        return PolesZerosStage(zeros, poles, float(a0), self.f_norm,
                               float(self.effective_sensitivity / a0), "M/S", "V")

    def self_noise_psd(self, f):
        """Johnson + suspension Brownian noise as ground velocity, (m/s)²/Hz (see Notes)."""
        f = np.asarray(f, dtype=float)
        out = np.zeros(f.shape)
        kt4 = 4 * BOLTZMANN * ROOM_TEMPERATURE
        if self.coil_resistance is not None:
            r = self.coil_resistance
            if self.shunt is not None:
                r = r * self.shunt / (r + self.shunt)
            h2 = np.abs(self.response(np.maximum(f, 1e-6))) ** 2
            out = out + kt4 * r / h2
        if self.mass is not None:
            w = 2 * np.pi * np.maximum(f, 1e-6)
            out = out + 2 * kt4 * self.damping * 2 * np.pi * self.natural_frequency / (
                self.mass * w * w)
        return out


@dataclass(frozen=True)
class Accelerometer(_Sensor):
    """MEMS-like accelerometer, flat in acceleration up to its bandwidth.

    H(s) = S·s·ω_c²/(s² + √2 ω_c s + ω_c²) V per m/s (a two-pole Butterworth roll-off at
    ``bandwidth``): the output is S volts per m/s² of acceleration s·v.

    Parameters
    ----------
    sensitivity : float, V/(m/s²)
    bandwidth : float, Hz
        −3 dB frequency of the roll-off.
    noise_density : float, (m/s²)/√Hz
        White acceleration noise.
    normalization_frequency : float or None, Hz
        Default bandwidth/10.
    """

    sensitivity: float
    bandwidth: float
    noise_density: float
    normalization_frequency: Optional[float] = None
    description: str = "accelerometer"

    def __post_init__(self):
        """Check the parameters (ValueError naming the first one out of range)."""
        check_range("sensitivity", self.sensitivity, 0.0, 1.0e6, "V/(m/s^2)")
        check_range("bandwidth", self.bandwidth, 0.0, 1.0e5, "Hz")
        check_range("noise_density", self.noise_density, 0.0, 1.0, "(m/s^2)/sqrt(Hz)",
                    lo_open=False)

    @property
    def f_norm(self):
        """Normalisation frequency of the metadata, Hz (default bandwidth/10)."""
        return float(self.normalization_frequency or self.bandwidth / 10.0)

    def poles_zeros(self):
        """Return the :class:`PolesZerosStage`: one zero at 0, two Butterworth poles."""
        wc = 2 * np.pi * self.bandwidth
        poles = (complex(-wc / math.sqrt(2), wc / math.sqrt(2)),
                 complex(-wc / math.sqrt(2), -wc / math.sqrt(2)))
        zeros = (0j,)
        sn = 2j * np.pi * self.f_norm
        shape = np.prod([sn - z for z in zeros]) / np.prod([sn - p for p in poles])
        a0 = 1.0 / abs(shape)
        k = self.sensitivity * wc * wc  # H = k·s/(s² + ...)
        return PolesZerosStage(zeros, poles, float(a0), self.f_norm, float(k / a0),
                               "M/S", "V")

    def self_noise_psd(self, f):
        """White acceleration noise as ground velocity: n²/ω², (m/s)²/Hz."""
        w = 2 * np.pi * np.maximum(np.asarray(f, dtype=float), 1e-6)
        return self.noise_density ** 2 / (w * w)


@dataclass(frozen=True)
class Ideal(_Sensor):
    """A flat, noiseless transducer of 1 V per m/s: today's exact ground velocity.

    Its poles-and-zeros stage has no poles or zeros (A0 = 1).
    """

    sensitivity: float = 1.0
    normalization_frequency: float = 10.0
    description: str = "ideal"

    def poles_zeros(self):
        """Return the :class:`PolesZerosStage` of a flat response (no poles, no zeros)."""
        return PolesZerosStage((), (), 1.0, float(self.normalization_frequency),
                               float(self.sensitivity), "M/S", "V")

    def apply(self, v, fs, zi=None):
        """Return ``(sensitivity·v, zi)``: no filter."""
        return self.sensitivity * np.asarray(v, dtype=float), zi


#: Datasheet presets (values as printed by the sources cited):
#:
#: * ``geophone_4.5hz``: a 4.5 Hz moving-coil geophone of the LGT-4.5 / GS-11D class,
#:   values measured by L. Cochrane, "LGT-4.5 Geophone Measurements"
#:   (seismicnet.com/geophone/lgt45_testing.html, X axis): coil 381 Ω, open-circuit
#:   damping 0.644, generator constant 0.287 V/(cm/s) = 28.7 V/(m/s), moving mass
#:   11.3 g, shunt 19 517 Ω for ζ = 0.707 (giving 0.282 V/(cm/s)); f₀ nominal 4.5 Hz.
#: * ``geophone_10hz``: SM-24 class, EGL EG-10HP-I "SM-24 equivalent" datasheet
#:   (egl-geophone.com): 10 Hz, coil 375 Ω, open-circuit damping 0.25, 28.8 V/(m/s),
#:   moving mass 11.0 g, shunt 1000 Ω giving damping 0.686 and 20.9 V/(m/s).
#: * ``accelerometer_mems``: ADXL356 class (Analog Devices ADXL356 data sheet: noise
#:   spectral density 75 µg/√Hz; ±10 g range 80 mV/g; analogue bandwidth 1.5 kHz).
#: * ``ideal``: :class:`Ideal`.
SENSOR_PRESETS = {
    "geophone_4.5hz": lambda: Geophone(4.5, 0.644, 28.7, coil_resistance=381.0,
                                       shunt=19517.0, mass=0.0113),
    "geophone_10hz": lambda: Geophone(10.0, 0.25, 28.8, coil_resistance=375.0,
                                      shunt=1000.0, mass=0.0110),
    "accelerometer_mems": lambda: Accelerometer(0.080 / G_N, 1500.0, 75e-6 * G_N),
    "ideal": lambda: Ideal(),
}


def sensor_preset(name):
    """Return a new sensor from :data:`SENSOR_PRESETS` by name (ValueError if unknown).

    Examples
    --------
    A geophone's velocity response, V/(m/s): S/(2ζ) at its natural frequency, S well above.

    >>> import numpy as np
    >>> from railvib_ros.instruments import sensor_preset
    >>> g = sensor_preset("geophone_4.5hz")
    >>> h = g.response(np.array([4.5, 200.0]))
    >>> bool(np.isclose(abs(h[0]), g.effective_sensitivity / (2 * g.effective_damping)))
    True
    >>> round(float(abs(h[1]) / g.effective_sensitivity), 3)
    1.0
    """
    if name not in SENSOR_PRESETS:
        raise ValueError(f"instrument = {name!r} is not a known preset; valid: "
                         f"{', '.join(sorted(SENSOR_PRESETS))}")
    return SENSOR_PRESETS[name]()


def correction_sos(sensor, fs, corner=1.0):
    """Second-order sections of the instrument correction C = HP/H at ``fs`` Hz.

    The estimate a monitoring system computes from the sensor's output volts: the inverse of
    the sensor's response regularised by a Butterworth high-pass of ``corner`` Hz whose order
    is the number of zeros of H at s = 0 (they cancel: a geophone's C is
    (s² + 2ζω₀s + ω₀²)/(G_eff (s² + √2 ω_c s + ω_c²))). Zeros of C beyond its poles are
    balanced by poles at 0.45·fs (the band edge), so C is proper. Bilinear transform.
    """
    from scipy import signal
    pz = sensor.poles_zeros()
    k = pz.stage_gain * pz.normalization_factor
    at0 = [z for z in pz.zeros if abs(z) == 0.0]
    other = [z for z in pz.zeros if abs(z) != 0.0]
    n0 = len(at0)
    wc = 2 * np.pi * corner
    hp = [wc * np.exp(1j * np.pi * (2 * m + n0 + 1) / (2 * n0)) for m in range(n0)]
    zeros = list(pz.poles)
    poles = hp + other
    extra = len(zeros) - len(poles)
    wb = 2 * np.pi * 0.45 * fs
    poles += [-wb] * max(0, extra)
    gain = (wb ** max(0, extra)) / k
    z, p, kd = signal.bilinear_zpk(np.array(zeros, dtype=complex), np.array(poles,
                                   dtype=complex), gain, fs)
    return signal.zpk2sos(z, p, kd)
