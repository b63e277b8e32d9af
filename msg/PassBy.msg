# One per pass-by: what is being streamed and from which inputs. Published by
# vehicle_track on `pass_by` with transient-local QoS so that late joiners learn it.
std_msgs/Header header     # stamp: simulated start time of the pass-by

uint32 id                  # pass-by id, increasing
string vehicle             # vehicle name (e.g. "passenger", "freight")
float64 speed              # m/s
float64[] axle_positions   # m, from the leading axle backwards
float64[] axle_loads       # N, static load per axle
string excitation          # "smooth", "unevenness" or "total"
uint32 seed                # unevenness random seed

builtin_interfaces/Time start_time   # simulated time of the first force sample
builtin_interfaces/Time end_time     # simulated time after the last force sample
float64 sample_rate        # Hz
uint32 n_samples           # total samples of the pass-by record
uint32 block_length        # samples per block (the last block may be shorter)
uint32 n_blocks            # number of blocks that will be sent
float64 passage_time       # s, train length / speed: averaging time of the band levels
string window              # analysis window for this excitation
float64 window_flat_fraction

string config_digest       # digest of the full configuration
string config_yaml         # the full configuration (ROS parameters YAML)
string software_version    # railvib_ros version
string[] defects           # labels of the defects acting in this pass-by ([] = none); the
                           # impacts are published on `events` (TrackEvent)
string physics_digest      # digest of what determines the results (Scenario.physics_digest): all parameters but stream.*, analysis.running_interval and the names
string mac                 # graph integrity: hex HMAC-SHA256 with the launch's key over topic, type and this message with mac = "" (docs/security.md); "" = untagged (no key)
