# A continuous monitoring site (railvib_site): the paper's soft ground and track,
# four receivers at 0, 8, 16 and 32 m with 4.5 Hz geophones on 24-bit digitisers at 1000 Hz,
# the quiet rural background noise, and the timetable of config/site_demo.yaml: eight trains
# in ten minutes (the passenger and freight presets, a locomotive, a coach, a freight wagon,
# the emu8 and a locomotive with 10 freight wagons; 20-40 m/s; a 50 mm wheel flat on the
# leading wheelset of the fourth: its impacts are events.csv's impact rows and the world's
# events). This file: the same
# site with every fault kind of railvib_ros.instruments scheduled (faults.*) and a recorder
# clock error, so a monitoring system is tested on a defect seen through faulty channels.
# Everything not listed takes the schema default (config/soft_passenger.yaml).
/**:
  ros__parameters:
    scenario:
      name: site_faults
      description: "site_demo with every fault kind scheduled"
    receivers:
      names: [geophone_00m, geophone_08m, geophone_16m, geophone_32m]
      x: [0.0, 0.0, 0.0, 0.0]
      y: [0.0, 8.0, 16.0, 32.0]
      z: [0.0, 0.0, 0.0, 0.0]
      instrument: [geophone_4.5hz]     # one preset for every receiver
    digitiser:
      sample_rate: 1000.0              # Hz (= simulation.sample_rate: no decimation stage)
      bits: 24
      full_scale: 2.5                  # V peak: 87 mm/s with the 4.5 Hz geophone
      gain: 1.0
      clock_offset: 0.004              # s: the recorder's clock is 4 ms fast ...
      drift_ppm: 20.0                  # ... and gains 20 ppm (12 ms in 10 min)
      jitter: 0.0005                   # s rms on each packet stamp
    site:
      noise: quiet_rural
      seed: 1
      start_time: "2026-01-01T00:00:00Z"
      network: RV
      stations: [S00, S01, S02, S03]
      location: ""
      channel: HHZ
    ground:
      table_max_distance: 390.0        # m: the far end of the freight train's straight track
    traffic:                           # timetable: start of each pass-by record
      times: [40.0, 130.0, 175.0, 215.0, 310.0, 360.0, 420.0, 520.0]      # s
      # the whole trains' cost and reach: config/site_demo.yaml
      vehicles: [passenger, locomotive, emu8, passenger, freight,
                 locomotive+freight_wagon+freight_wagon+freight_wagon+freight_wagon+freight_wagon+freight_wagon+freight_wagon+freight_wagon+freight_wagon+freight_wagon,
                 coach, freight_wagon]
      speeds: [25.0, 20.0, 40.0, 35.0, 22.0, 25.0, 30.0, 28.0]           # m/s
      wheel_flats: [0.0, 0.0, 0.0, 0.05, 0.0, 0.0, 0.0, 0.0]  # m: a 50 mm flat, 35 m/s train
    faults:                            # one of each kind (railvib_ros.instruments.FAULT_KINDS)
      kinds: [dropout, spike, dead, stuck, hum, polarity, misorientation, clock_jump,
              gain_drift]
      receivers: [geophone_00m, geophone_08m, geophone_16m, geophone_32m, geophone_08m,
                  geophone_32m, geophone_16m, geophone_08m, geophone_00m]
      starts: [60.0, 125.0, 300.0, 400.0, 0.0, 500.0, 200.0, 300.0, 100.0]         # s
      durations: [2.5, 30.0, 60.0, 45.0, 600.0, 100.0, 100.0, 60.0, 500.0]         # s
      # spike: of full scale; hum: V; tilt: deg; clock_jump: s (S01's clock 0.25 s ahead
      # over the freight at 310 s); gain_drift: relative (S00's sensitivity -30 % at 600 s)
      amplitudes: [0.0, 0.2, 0.0, 0.0, 0.002, 0.0, 30.0, 0.25, -0.3]
