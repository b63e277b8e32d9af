# A triggered (transient) record of a station's vibration monitor: the waveform of every
# channel with pre- and post-trigger time (monitor.trigger.*), what transients/*.mseed holds.
# Published by the instruments node of the station on `monitor/transient` (reliable,
# transient local, depth 100).
#
# header.stamp:    site time of the record's first sample (site/clock epoch + start_sample/fs)
std_msgs/Header header

string station
uint32 number              # 0, 1, 2, ... per station
uint64 start_sample        # the record is samples [start_sample, start_sample + n_samples)
uint64 on_sample           # the trigger's first sample
uint64 off_sample          # the trigger's last sample
float64 sample_rate        # Hz
uint32 n_samples
string trigger             # level | sta_lta
uint32 n_triggers          # triggers merged into this record
bool cut                   # ended by monitor.trigger.max_length
uint32 missing_samples
string[] channel_ids       # (n_channels,)
int32[] counts             # (n_samples * n_channels,) row-major, digitiser counts
float64[] velocity         # (n_samples * n_channels,) row-major, m/s (instrument-corrected)
float64[] ppv              # (n_channels,) m/s
string mac                 # graph integrity: hex HMAC-SHA256 with the launch's key over topic, type and this message with mac = "" (docs/security.md); "" = untagged (no key)
