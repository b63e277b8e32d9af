# State of health of a station's vibration monitor over samples [start_sample, end_sample)
# (monitor.soh_interval s), what soh.csv holds; the first carries the start-up self-test
# (the geophones' calibration-step response fitted). Published by the instruments node of
# the station on `monitor/soh` (reliable, transient local, depth 100).
#
# header.stamp:    site time of the period's first sample
std_msgs/Header header

string station
uint32 index
uint64 start_sample
uint64 end_sample
float64 sample_rate                    # Hz
uint64 delivered_samples               # all channels
uint64 clipped_samples
uint32 gaps                            # sequence gaps so far
float64 clock_offset                   # s, recorder clock minus site time at the first sample
string clock_status                    # locked (|offset| <= 1 ms) | offset
float64 supply_voltage                 # V (simulated)
float64 temperature                    # degC (simulated)
string[] self_test_channels            # (n_tests,) SEED ids; empty after the first record
string[] self_test_status              # pass | fail | n/a
float64[] self_test_natural_frequency  # Hz
float64[] self_test_damping            # fraction of critical
float64[] self_test_sensitivity        # V/(m/s), effective (with the shunt)
string mac                             # graph integrity: hex HMAC-SHA256 with the launch's key over topic, type and this message with mac = "" (docs/security.md); "" = untagged (no key)
