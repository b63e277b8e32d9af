# One-third octave band levels of one component of the ground velocity (see `component`;
# the vertical by default) at one receiver for one pass-by (or a running interim result).
# Published by analyser on `octave_bands`.
#
# Bands per IEC 61260-1 (base 10): exact mid-band frequencies 1000*10^(x/10) Hz,
# edges at exact*10^(+-1/20), labelled with the nominal values.
# Level L = 10*lg(mean-square velocity in the band / reference_velocity^2), the mean
# square taken over averaging_time.
std_msgs/Header header     # stamp: simulated time at the end of the analysed record

uint32 pass_by_id
string receiver            # receiver name
float64 receiver_x         # m, track frame
float64 receiver_y         # m
float64 receiver_z         # m
string excitation          # "smooth", "unevenness" or "total"

float64[] frequencies      # Hz, nominal band centres
float64[] exact_frequencies  # Hz, exact base-10 mid-band frequencies
float64[] levels           # dB re reference_velocity; -999.0 marks a band with no energy (never NaN/-inf)
float64 reference_velocity # m/s (1e-9)
float64 averaging_time     # s, time over which the band mean squares are averaged
float64 record_time        # s, length of the analysed record: the response to the windowed forces
                           # (force record + ground response length), = bands.csv record_time_s
string window              # "rectangular", "hann" or "tukey"
float64 window_flat_fraction  # flat fraction of the Tukey window (0 for the others)

bool running               # true for an interim (running) result, false for the pass-by result
bool complete              # false if blocks were lost in this pass-by: levels are then incomplete
string config_digest       # digest of the configuration that produced the stream
string component           # velocity component: "z" (vertical), "x" (along the track) or
                           # "y" (left), as GeophoneArray.components
string incomplete_reason   # why complete is false, comma-separated: gap, upstream, conflict, publishers, stale ("" if complete)
string physics_digest      # of the PassBy: what determines these levels (independent of stream.*)
string[] warnings          # the scenario's warnings (config.Scenario.warnings), e.g. a trans-Rayleigh train; [] if none
# analyser.input sensors (an event the analyser detected in the sensors' data; pass_by_id
# is then the station's event number, 0, 1, ...): empty/zero for the ideal input
string station                       # SEED station code of the recorder the event is from
builtin_interfaces/Time event_start  # site clock: the event record's first sample
builtin_interfaces/Time event_end    # site clock: after the record's last sample
uint32[] truth_pass_by_ids           # reporting only: ground-truth trains (pass_by ids) the record overlaps
string mac                 # graph integrity: hex HMAC-SHA256 with the launch's key over topic, type and this message with mac = "" (docs/security.md); "" = untagged (no key)
