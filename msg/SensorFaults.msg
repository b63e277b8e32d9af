# The faults injected into one station's channels: the ground truth a sensor-health monitor is
# scored against. Published once by instruments_<STATION> on `sensors/faults` (reliable,
# transient local) when the site clock is known, with no fault if the station has none.
# header.stamp: site time 0 (the fault windows are in site time, as events.csv's rows).
std_msgs/Header header
string station
string config_digest
InstrumentFault[] faults
string mac                 # graph integrity: hex HMAC-SHA256 with the launch's key over topic, type and this message with mac = "" (docs/security.md); "" = untagged (no key)
