# One interval value record of a station's vibration monitor (railvib_ros.monitor,
# monitor.interval s): what intervals.csv holds. Published by the instruments node of the
# station on `monitor/interval` (reliable, transient local, depth 100).
#
# header.stamp:    site time of the interval's first sample (site/clock epoch + start_sample/fs)
# Samples are numbered from 0 by the station (SensorRaw.first_sample).
std_msgs/Header header

string station
uint32 index               # 0, 1, 2, ...
uint64 start_sample        # the interval is samples [start_sample, end_sample)
uint64 end_sample
float64 sample_rate        # Hz
bool complete              # false: the last interval, cut short by the end of the stream
uint32 missing_samples     # samples of the interval not delivered on some channel
string[] channel_ids       # (n_channels,) SEED ids NET.STA.LOC.CHA
string[] channel_receivers # (n_channels,) receiver of each channel
string[] components        # (n_channels,) x, y or z
float64[] ppv              # (n_channels,) m/s, peak particle velocity max |v|
float64[] frequency        # (n_channels,) Hz, zero-crossing frequency of the PPV (0 = unknown)
int64[] peak_sample        # (n_channels,) sample of the PPV (-1: none delivered)
float64[] kb_fmax          # (n_channels,) KB_F max (DIN 4150-2), dimensionless
string[] receivers         # (n_receivers,)
float64[] resultant        # (n_receivers,) m/s, max over t of |(v_x, v_y, v_z)|
string mac                 # graph integrity: hex HMAC-SHA256 with the launch's key over topic, type and this message with mac = "" (docs/security.md); "" = untagged (no key)
