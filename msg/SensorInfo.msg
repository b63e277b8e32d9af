# Response metadata of every channel of the site: enough to correct `sensors/raw` without
# the YAML. Published once by the instruments node on `sensors/info` (transient local).
# channels[c] is channel c of SensorRaw.counts (the same order as its channel_ids:
# receiver j, component k at j * n_components + k); orientation as SEED/StationXML.
# header.stamp: site time 0 (the sensors/raw stamps add the recorder's clock error;
# the world's pass_by and events are stamped on this clock without it).
std_msgs/Header header
string config_digest
ChannelResponse[] channels
string mac                 # graph integrity: hex HMAC-SHA256 with the launch's key over topic, type and this message with mac = "" (docs/security.md); "" = untagged (no key)
