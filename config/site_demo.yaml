# A continuous monitoring site (railvib_site): the paper's soft ground and track,
# four receivers at 0, 8, 16 and 32 m with 4.5 Hz geophones on 24-bit digitisers at 1000 Hz,
# the quiet rural background noise, and a timetable of eight trains in ten minutes (the
# passenger and freight presets, a locomotive, a coach, a freight wagon, the 8-car multiple
# unit emu8 and a locomotive with 10 freight wagons; 20-40 m/s; a 50 mm wheel flat on the
# leading wheelset of the fourth: its impacts are events.csv's impact rows, Hertzian
# contact). No injected faults (config/site_faults.yaml has them).
# Everything not listed takes the schema default (config/soft_passenger.yaml).
/**:
  ros__parameters:
    scenario:
      name: site_demo
      description: "Continuous site: 4 geophones, quiet rural noise, 8 trains in 10 min"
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
      # presets, one-car consists (vehicle.consist) and two whole trains: the 8-car
      # multiple unit (emu8, 190 m) and a locomotive with 10 freight wagons (249 m). A
      # whole train runs on a circle sized for it (329 and 428 bays) for 2 laps
      # (traffic.site_laps), so its straight track reaches 385 m from the receivers:
      # ground.table_max_distance 390 m. Cost (docs/design.md, bench/bench_site.py; 2-core
      # shared machine, load 4-8): first run, cold cache, 1-2.5 min per whole train (its
      # exact-distance ground mobilities; the single cars' 44 s), then per run 4-8 s
      # (emu8) and 11-15 s (freight) of track model and convolution; the site 600 s at
      # 20-43x real time; peak memory 3.5 GB (two trains at a time).
      vehicles: [passenger, locomotive, emu8, passenger, freight,
                 locomotive+freight_wagon+freight_wagon+freight_wagon+freight_wagon+freight_wagon+freight_wagon+freight_wagon+freight_wagon+freight_wagon+freight_wagon,
                 coach, freight_wagon]
      speeds: [25.0, 20.0, 40.0, 35.0, 22.0, 25.0, 30.0, 28.0]           # m/s
      wheel_flats: [0.0, 0.0, 0.0, 0.05, 0.0, 0.0, 0.0, 0.0]  # m: a 50 mm flat, 35 m/s train
