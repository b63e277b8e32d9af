# One block of ground velocity at the virtual geophones, for one pass-by.
# Published by ground_propagation on two topics:
# * `geophones/velocity` (window = ""): the sensor stream, the response to the
#   UNWINDOWED forces, what a geophone records; blocks aligned with the force blocks
#   (block k covers the samples of force block k).
# * `geophones/analysis` (window = "hann", "tukey" or "rectangular"): the analysis stream,
#   the response to the forces multiplied by the pass-by's analysis window (PassBy.window
#   over PassBy.n_samples), continued with zero force until the whole response is out.
#   Its record starts `lead` (0.25 s) before the first force sample and has the length of
#   the offline spectral DFT (hybrid.spectral_length: record + 4 s response, a fast size),
#   so its periodogram (no further window) is the offline S_vv = |sum_i Y_i F_i|^2/T.
#
# header.stamp:    simulated time of the first sample of the block
# header.frame_id: the track frame (see SleeperForces)
std_msgs/Header header

uint32 pass_by_id          # matches PassBy.id
uint32 sequence            # block number within the pass-by, 0, 1, 2, ... (gaps = data loss)
bool last                  # true on the final block of the pass-by
bool complete              # false if an input gap was detected upstream in this pass-by
string window              # "" = sensor stream (unwindowed forces); else the force window
                           # of the analysis stream: "hann", "tukey" or "rectangular"
float64 window_flat_fraction  # flat fraction of the Tukey force window (0 otherwise)

float64 sample_rate        # Hz
uint32 n_samples           # samples in this block
string[] receiver_names    # (n_receivers,)
float64[] receiver_x       # (n_receivers,) m, track frame
float64[] receiver_y       # (n_receivers,) m, track frame (lateral, left positive)
float64[] receiver_z       # (n_receivers,) m, track frame (0 = ground surface)
string units               # "m/s"
# Velocity components of every receiver, in this order: a subset of ["x", "y", "z"] with
# "z" (parameter receivers.components; default ["z"]). Track frame, REP 103: x along the
# track (direction of travel), y left, z UP (the physics core's vertical is downward
# positive; the node flips z, and only z, when packing).
# One message carries all components of a block rather than one message (or topic) per
# component: the components of a sample share one stamp, sequence number and gap/complete
# state, so a triaxial record cannot be torn apart by a lost message, the intake and gap
# logic stays the one of the single-component stream, and a vertical-only stream
# (components = ["z"]) has exactly the layout it had before.
string[] components         # [] is read as ["z"] (senders of the single-component stream)
float64[] velocities       # (n_samples * n_receivers * n_components,) m/s, row-major
                           # (samples, receivers, components): channel j*n_components + c
                           # is component components[c] of receiver j
string mac                 # graph integrity: hex HMAC-SHA256 with the launch's key over topic, type and this message with mac = "" (docs/security.md); "" = untagged (no key)
