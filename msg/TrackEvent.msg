# One per defect impact (ground truth: a wheel meeting a wheel flat, rail dip, rail joint or
# voided sleeper).
# Published by vehicle_track on `events` (reliable, transient local) when the pass-by starts,
# before its first force block, in time order; the same events as railvib_predict's events.csv.
std_msgs/Header header       # stamp: simulated time the defect's centre is at the contact

uint32 pass_by_id            # PassBy.id of the pass-by
uint32 index                 # event number within the pass-by (time order), 0-based
uint32 n_events              # events of this pass-by
string kind                  # "wheel_flat", "rail_dip", "rail_joint" or "voided_sleeper"
uint32 defect                # index into PassBy.defects
uint32 wheelset              # 0 = leading axle
float64 position             # m, straight-track x of the wheel then (track frame)
float64 time_from_start      # s, from the first force sample of the pass-by

float64 peak_force           # N, largest contact force of the impact
builtin_interfaces/Time peak_time   # simulated time of peak_force
float64 min_force            # N, smallest contact force of the impact (0: contact lost)
float64 static_load          # N, static load of the wheelset
bool contact_lost            # the wheel left the rail
string mac                 # graph integrity: hex HMAC-SHA256 with the launch's key over topic, type and this message with mac = "" (docs/security.md); "" = untagged (no key)
