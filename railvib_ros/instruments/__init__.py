"""Virtual instruments: transducers, digitisers, their response chain, noise and faults.

A virtual geophone used to publish the exact ground velocity. A real installation delivers
digitiser counts from a transducer: this module is the part in between, pure numpy/scipy.

Signal chain (one channel)::

    ground velocity v (m/s, z up)  + site background noise + sensor self-noise (as ground motion)
      -> sensor  H_s(f)  V per m/s            (Geophone | Accelerometer | Ideal)
      -> digitiser: preamp gain (V/V), anti-alias FIR + decimation, clock, ADC (counts)

Response metadata as ObsPy holds it (``obspy.core.inventory.response``): a chain of stages —
the sensor's poles and zeros in rad/s (Laplace, ``LAPLACE (RADIANS/SECOND)``) with a
normalisation factor A0 at a stated frequency and a stage gain, then the digitiser's gain in
counts per volt, then the decimation FIR (gain 1 at 0 Hz) — and an overall sensitivity at
one frequency that the product of the stages reproduces (:class:`Response`). StationXML
(:mod:`railvib_ros.io.seismo`) is a serialisation of that chain, not a second model.

Conventions: SI units; e^{+iωt}, s = iω = 2πif; velocity positive upward (REP 103 z) at the
instruments, so the hybrid model's downward-positive velocity is negated before the sensor.
Levels in dB re 1e-9 m/s (one-third octave bands, :mod:`railvib_ros.analysis.octave`).

Discrete-time realisation: the sensor's analogue response is applied at the model's sample
rate as the bilinear transform of its poles and zeros (``scipy.signal.bilinear_zpk``, then
second-order sections). The frequency warping f_a = (fs/π)·tan(πf/fs) changes |H| by less
than 0.01 dB in the flat band of a 4.5 Hz or 10 Hz geophone up to 100 Hz at fs = 1 kHz
(test_instruments: ``test_discrete_sensor_matches_analogue``).

Modules, along the signal chain: :mod:`.response` (the stage chain), :mod:`.transducers`
(sensors, presets, the instrument correction), :mod:`.noise` (site and self-noise),
:mod:`.digitiser` (FIR decimation, clock, ADC), :mod:`.faults` (scheduled faults) and
:mod:`.health` (per-channel health: clipping, faults). Everything public is importable
from ``railvib_ros.instruments``.
"""

from .digitiser import (FIR_ATTENUATION, FIR_PASS, FIR_STOP, SUPPORTED_RATES, Channel,
                        Digitised, Digitiser, DigitiserStream, decimation_fir)
from .faults import (ADC_DYNAMIC_RANGE, FAULT_KINDS, FAULT_UNITS, CountFaults, Fault,
                     adc_noise_counts, apply_count_faults, apply_ground_faults,
                     apply_volt_faults, clock_steps, clock_unlocked)
from .health import CLIP_HOLD, ChannelHealth, ChannelStatus
from .noise import NOISE_FRAME, SITE_NOISE, NoiseSource, noise_from_psd, site_noise_psd
from .response import (FIRStage, GainStage, PolesZerosStage, Response, cosine_taper,
                       frequency_taper, remove_response)
from .transducers import (BOLTZMANN, G_N, ROOM_TEMPERATURE, SENSOR_PRESETS, Accelerometer,
                          Geophone, Ideal, correction_sos, sensor_preset)

__all__ = [
    "PolesZerosStage", "GainStage", "FIRStage", "Response", "Geophone", "Accelerometer",
    "Ideal", "Digitiser", "Digitised", "SENSOR_PRESETS", "sensor_preset", "SITE_NOISE",
    "site_noise_psd", "noise_from_psd", "FAULT_KINDS", "Fault", "SUPPORTED_RATES",
    "BOLTZMANN", "ROOM_TEMPERATURE", "Channel", "decimation_fir", "apply_ground_faults",
    "apply_volt_faults", "apply_count_faults", "DigitiserStream", "NoiseSource",
    "CountFaults", "correction_sos", "G_N", "NOISE_FRAME", "FIR_PASS", "FIR_STOP",
    "FIR_ATTENUATION", "ChannelHealth", "ChannelStatus", "CLIP_HOLD", "remove_response",
    "cosine_taper", "frequency_taper", "ADC_DYNAMIC_RANGE", "FAULT_UNITS", "adc_noise_counts",
    "clock_steps", "clock_unlocked",
]
