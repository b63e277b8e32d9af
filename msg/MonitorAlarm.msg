# A change of a station's alarm level (railvib_ros.monitor, monitor.alarm_levels with
# monitor.alarm_hysteresis). Published by the instruments node of the station on
# `monitor/alarm` (reliable, transient local, depth 100).
#
# header.stamp:    site time of the sample that changed the level
std_msgs/Header header

string station
uint64 sample              # the station's sample that changed the level
float64 sample_rate        # Hz
uint8 previous_level       # 0 = none, k = monitor.alarm_levels[k - 1]
uint8 level
float64 value              # m/s, max |v| of the station's channels at that sample
float64 threshold          # m/s, the level crossed (raising L_k; clearing L_k (1 - hysteresis))
string mac                 # graph integrity: hex HMAC-SHA256 with the launch's key over topic, type and this message with mac = "" (docs/security.md); "" = untagged (no key)
