# Assessment of the ground velocity at one receiver for one pass-by to the standards
# monitoring reports to (railvib_ros.assessment.evaluate), with running values of the site.
# Published by analyser on `assessment`; alarms from the same numbers on /diagnostics.
# Never NaN or -inf (railvib_ros.nodes._analyser_msgs): a value that is not rated is -1
# (kb_ftr, din4150_2_met, dominant_frequency, dominant_frequency_fft); vdb_max of a record
# without energy (running rms 0) is -999.0.
std_msgs/Header header     # stamp: simulated time at the end of the analysed record

uint32 pass_by_id
string receiver
string excitation          # "smooth", "unevenness" or "total"

# DIN 4150-2 / DIN 45669-1: KB (velocity / 1 mm/s, weighted), F time weighting tau = 0.125 s
string kb_range            # "building" (band 1-80 Hz) or "rail" (4-315 Hz)
float64 kb_fmax            # max of KB_F(t) over the pass-by
float64[] kb_fti           # Takt maxima of the 30 s Takte (site clock) the pass-by's record touched
float64 kb_ftm             # sqrt(mean KB_FTi^2), KB_FTi <= 0.1 counted as 0
float64 kb_ftr             # assessment level of assessment.trains_per_period such pass-bys; -1 not rated
float64 a_u                # guide values of the area category, period and source
float64 a_o
float64 a_r
int8 din4150_2_met         # 1 met, 0 not met, -1 not rated (A_u < KB_Fmax <= A_o, no KB_FTr)
string din4150_2_rule      # which rule decided: "KB_Fmax<=A_u", "KB_Fmax>A_o", "KB_FTr<=A_r", ...

# DIN 4150-3: peak particle velocity and its dominant frequency
float64 peak_particle_velocity   # m/s
float64 dominant_frequency       # Hz, zero crossings around the peak; -1 if the half-wave is cut (or no signal)
float64 dominant_frequency_fft   # Hz, spectral peak of the 4 s around the peak; -1 if not rated
float64 din4150_3_line           # m/s, guideline of assessment.building_class at that frequency
bool din4150_3_ok

# FTA 2018: max of the 1 s running rms, dB re 1 uin/s (2.54e-8 m/s)
float64 vdb_max                  # VdB; -999.0 if the running rms is 0 (no energy)
float64 fta_limit                # VdB, Table 6-3 criterion of the category and event frequency
bool fta_ok

# BS 6472-1 / ISO 2631-1: weighted acceleration (exact derivative of the velocity), Wb
# for the vertical, Wd for a horizontal component
float64 vdv_b                    # m s^-1.75, this pass-by (horizontal components: Wd, see below)
float64 a_w_rms                  # m/s^2, over the record

# running values of the current assessment period of the site (day 06-22 h, night 22-06 h
# local time = UTC + assessment.utc_offset; they restart when a Takt of the next one comes).
# Takte on the site clock: Takt k is [30 k, 30 k + 30) s of the stamps; a Takt that two
# pass-bys share is one, with the larger maximum.
float64 vdv_b_total              # m s^-1.75, (sum of the pass-bys' VDV_b^4)^(1/4) (ISO 2631-1 eq. 11)
float64 kb_ftm_total             # KB_FTm over the period's Takte
uint32 takte_total               # Takte of the period so far
float64 kb_ftr_total             # KB_FTr of the period from its Takte so far (30 s each)

uint8 level                      # 0 OK, 1 WARN, 2 ERROR (as diagnostic_msgs/DiagnosticStatus)
string message                   # why WARN/ERROR; empty when OK
bool complete                    # false if blocks were lost in this pass-by
string config_digest

# three-component receivers (receivers.components): the values above are the maximum over
# components (railvib_ros.assessment.evaluate_components; DIN 4150-2 each component, the
# largest, one KB weighting for every direction; DIN 4150-3 the largest PPV with that
# component's frequencies and line; BS 6472-1 VDV_b and a_w_rms the largest, Wd-weighted
# for x and y, Wb for z)
string[] components              # e.g. ["x", "y", "z"]; ["z"] vertical only
float64[] kb_fmax_components     # KB_Fmax per component, in the order of components
float64[] ppv_components         # m/s, PPV per component
string kb_fmax_component         # component of kb_fmax
string ppv_component             # component of peak_particle_velocity, dominant_frequency*
string[] warnings          # the scenario's warnings (config.Scenario.warnings), e.g. a trans-Rayleigh train; [] if none
builtin_interfaces/Time takt_start       # start of the first Takt of kb_fti (a multiple of 30 s)
string period                    # "day" | "night": whose guide values a_u, a_o, a_r judge this pass-by
string site_period               # "day" | "night": the period of the running values
builtin_interfaces/Time site_period_start  # when that period began (06:00 or 22:00 local time)
# analyser.input sensors (an event the analyser detected in the sensors' data; pass_by_id
# is then the station's event number, 0, 1, ...): empty/zero for the ideal input
string station                       # SEED station code of the recorder the event is from
builtin_interfaces/Time event_start  # site clock: the event record's first sample
builtin_interfaces/Time event_end    # site clock: after the record's last sample
uint32[] truth_pass_by_ids           # reporting only: ground-truth trains (pass_by ids) the record overlaps
string mac                 # graph integrity: hex HMAC-SHA256 with the launch's key over topic, type and this message with mac = "" (docs/security.md); "" = untagged (no key)
