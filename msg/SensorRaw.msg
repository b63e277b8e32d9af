# One block of digitiser counts of a receiver array: what the recorders deliver.
# Published by the instruments node on `sensors/raw`, continuously (site noise between trains).
#
# header.stamp:    the recorder's clock reading at the first sample of the block, including
#                  its offset, drift and the packet's timestamp jitter (digitiser.*)
# header.frame_id: the track frame
# A block whose samples are all missing (dropout on every channel) is not published: its
# sequence number is skipped. Samples missing on some channels only have valid = 0 there.
std_msgs/Header header

uint64 sequence            # block number, 0, 1, 2, ... (gaps = blocks not delivered)
uint64 first_sample        # index of the block's first sample in the recorder's stream
float64 sample_rate        # Hz, the digitiser's nominal rate (its own clock)
uint32 n_samples           # samples in this block
string[] channel_ids       # (n_channels,) SEED ids NET.STA.LOC.CHA
string[] receiver_names    # (n_channels,)
int32[] counts             # (n_samples * n_channels,) row-major (samples, channels)
uint8[] valid              # (n_samples * n_channels,) 0 = sample missing (dropout)
uint8[] clipped            # (n_samples * n_channels,) 1 = ADC at full scale
# The recorder's clock at the block's first sample (what it knows of its own timing, as
# miniSEED's "clock locked" flag and blockette 1001's timing quality): CLOCK_UNKNOWN (the
# default: a publisher that does not say), CLOCK_LOCKED, or CLOCK_UNLOCKED while a clock
# fault acts (its GPS lost: the stamps may be off); timing_quality 0 ... 100 %
# (railvib_ros.io.seismo.timing_quality of the clock's error; 100 locked), read only when
# clock_state is not CLOCK_UNKNOWN.
uint8 CLOCK_UNKNOWN=0
uint8 CLOCK_LOCKED=1
uint8 CLOCK_UNLOCKED=2
uint8 clock_state
uint8 timing_quality
string mac                 # graph integrity: hex HMAC-SHA256 with the launch's key over topic, type and this message with mac = "" (docs/security.md); "" = untagged (no key)
