# One fault injected into one recorded channel (ground truth: events.csv's fault rows, the
# same kind, channel, window and amplitude; railvib_ros.instruments.faults).
string kind                      # one of railvib_ros.instruments.FAULT_KINDS
string channel_id                # SEED id NET.STA.LOC.CHA
builtin_interfaces/Time start    # site time (true time) the fault starts acting
builtin_interfaces/Time end      # site time it stops (start + duration)
float64 amplitude                # in `unit`; 0 for the kinds that take none
string unit                      # "fraction of full scale" (spike), "V" (hum), "deg"
                                 # (misorientation), "s" (clock_jump), "relative" (gain_drift), ""
float64 frequency                # Hz: hum's mains frequency; 0 for the other kinds
