# One block of a DAS fibre's axial strain rate (topic das/strain_rate, ground_propagation with
# das.enabled: true; railvib_ros/das.py, docs/das.md). The fibre along the track read as
# n_channels channels, each the strain rate along the fibre averaged over gauge_length.
std_msgs/Header header       # stamp: time of the first sample; frame_id "track"
uint32 pass_by_id            # PassBy.id of the pass-by whose forces these are
uint32 sequence              # block number within the pass-by, from 0, no gaps
bool last                    # the last block of the pass-by (its whole response is out)
float64 sample_rate          # Hz (das.sample_rate)
float64 gauge_length         # m
uint32 n_samples             # samples of this block
uint32 n_channels
# The channels, in every block (a late joiner needs nothing else): arclength along the
# fibre, m, and position in the track frame (REP 103: x along the track, y left), m.
float64[] channel_s
float64[] channel_x
float64[] channel_y
float32[] strain_rate        # (n_samples * n_channels,) 1/s, row-major (samples, channels)
string mac                   # graph integrity: hex HMAC-SHA256 with the launch's key over topic, type and this message with mac = "" (docs/security.md); "" = untagged (no key)
