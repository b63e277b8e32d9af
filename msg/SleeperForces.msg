# One block of vertical forces on the ground under the sleepers of the straight
# (unwrapped) track, for one pass-by. Published by vehicle_track on `sleeper_forces`.
#
# header.stamp:    simulated time of the first sample of the block
# header.frame_id: the track frame (x along the track in the direction of travel,
#                  y to the left, z up; origin on the centre line at mid-section)
std_msgs/Header header

uint32 pass_by_id          # matches PassBy.id
uint32 sequence            # block number within the pass-by, 0, 1, 2, ... (gaps = data loss)
bool last                  # true on the final block of the pass-by

float64 sample_rate        # Hz
uint32 n_samples           # samples in this block
float64[] sleeper_x        # (n_sleepers,) m, sleeper positions along the track (track frame x)
float64[] load_offsets     # (n_load_points,) m, lateral offsets y of the load points of every
                           # sleeper; each sleeper force is split equally over them
float64[] forces           # (n_samples * n_sleepers,) N, row-major (samples, sleepers):
                           # force of the sleeper on the ground, downward (compression) positive
string mac                 # graph integrity: hex HMAC-SHA256 with the launch's key over topic, type and this message with mac = "" (docs/security.md); "" = untagged (no key)
