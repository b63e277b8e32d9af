# Assessment metrics of one component of the ground velocity (see `component`; the
# vertical by default) at one receiver for one pass-by.
# Published by analyser on `metrics`.
std_msgs/Header header     # stamp: simulated time at the end of the analysed record

uint32 pass_by_id
string receiver
string excitation          # "smooth", "unevenness" or "total"

float64 peak_particle_velocity   # m/s, max |v| (PPV)
float64 rms_velocity             # m/s, rms over the passage time
float64 max_running_rms          # m/s, max of the 1 s running rms (v_eff,max, "slow"-like)
float64 max_level                # dB re 1e-9 m/s of max_running_rms; -999.0 if it is 0 (never NaN/-inf)
float64 vibration_dose_value     # m s^-1.75, unweighted VDV of the acceleration
float64 passage_time             # s
bool complete                    # false if blocks were lost in this pass-by
string config_digest
string component                 # "z" (vertical), "x" (along the track) or "y" (left)
string incomplete_reason         # why complete is false (as in OctaveBands; "" if complete)
string physics_digest            # of the PassBy (independent of stream.*)
string[] warnings          # the scenario's warnings (config.Scenario.warnings), e.g. a trans-Rayleigh train; [] if none
# analyser.input sensors (an event the analyser detected in the sensors' data; pass_by_id
# is then the station's event number, 0, 1, ...): empty/zero for the ideal input
string station                       # SEED station code of the recorder the event is from
builtin_interfaces/Time event_start  # site clock: the event record's first sample
builtin_interfaces/Time event_end    # site clock: after the record's last sample
uint32[] truth_pass_by_ids           # reporting only: ground-truth trains (pass_by ids) the record overlaps
string mac                 # graph integrity: hex HMAC-SHA256 with the launch's key over topic, type and this message with mac = "" (docs/security.md); "" = untagged (no key)
