# One block of ground velocity at the virtual geophones, for one pass-by.
# Published by ground_propagation on `geophones/velocity`.
#
# header.stamp:    simulated time of the first sample of the block
# header.frame_id: the track frame (see SleeperForces)
std_msgs/Header header

uint32 pass_by_id          # matches PassBy.id
uint32 sequence            # block number within the pass-by, 0, 1, 2, ... (gaps = data loss)
bool last                  # true on the final block of the pass-by
bool complete              # false if an input gap was detected upstream in this pass-by

float64 sample_rate        # Hz
uint32 n_samples           # samples in this block
string[] receiver_names    # (n_receivers,)
float64[] receiver_x       # (n_receivers,) m, track frame
float64[] receiver_y       # (n_receivers,) m, track frame (lateral, left positive)
float64[] receiver_z       # (n_receivers,) m, track frame (0 = ground surface)
string units               # "m/s"
string component           # "z": vertical velocity, positive upward (REP 103)
float64[] velocities       # (n_samples * n_receivers,) m/s, row-major (samples, receivers)
