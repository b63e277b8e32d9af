# The reference case (soft ground, passenger vehicle, 25 m/s) with a 50 mm rounded wheel flat
# on the third wheelset: what a trackside monitor is built to detect. Impacts need the Hertz
# contact with loss of contact; the contact is resolved at 20 kHz and the sleeper forces are
# decimated (anti-alias FIR) to the 1 kHz stream rate (railvib_ros.track.model.simulate).
# The ground truth of every impact is in the prediction's events.csv and on the `events` topic.
/**:
  ros__parameters:
    scenario:
      name: soft_passenger_wheel_flat
      description: "Reference case with a 50 mm rounded wheel flat on wheelset 2"
    track:
      mode_cutoff: 6000.0          # Hz: impact peaks converge (< 2 % for 12 kHz); 3 kHz is ~3 % off
    vehicle:
      contact: hertz               # loss of contact at the impacts
    defects:
      wheel_flat:                  # parallel arrays, one entry per flat
        wheelset: [2]              # third axle
        length: [0.05]             # m
        depth: [0.0]               # m; 0.0 = L^2/(16 R) = 0.34 mm for R = 0.46 m
        start: [0.0]               # m of tread from the contact at t = 0
        shape: [rounded]
      contact_sample_rate: 20000.0 # Hz
