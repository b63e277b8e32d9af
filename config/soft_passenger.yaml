# The paper's reference case (Triepaischajonsak & Thompson, J. Sound Vib. 335 (2015)):
# soft ground (Table 1), Table 2 track, passenger vehicle (Table 3) at 25 m/s, receivers on
# the ground surface at 0, 8, 16 and 32 m from the track centre line at mid-section.
# ROS 2 parameters file: every node of the graph and `railvib_predict` read it.
# SI units; track frame (REP 103): x along the track, y left, z up, origin at mid-section.
/**:
  ros__parameters:
    scenario:
      name: soft_passenger
      description: "Paper reference case: soft ground, passenger vehicle, 25 m/s"
    ground:                        # Table 1: 3.0 m layer over a half-space, eta = 0.1
      thickness: [3.0]             # m, finite layers top-down (the half-space follows)
      cp: [240.0, 700.0]           # m/s, layer then half-space
      cs: [120.0, 350.0]           # m/s
      density: [1800.0, 2000.0]    # kg/m^3
      loss_factor: [0.1, 0.1]      # hysteretic: lambda(1 + i eta), mu(1 + i eta)
      load_diameter: 0.6           # m, uniformly loaded disc at each load point
      table_max_distance: 100.0    # m, mobility table 0..100 m
      table_step: 0.2              # m
      table_frequency_step: 0.5    # Hz
      table_max_frequency: 300.0   # Hz
    ballast:                       # Table 2, section 4.1
      stiffness: 1.89e+8           # N/m per sleeper
      damping: 1.32e+5             # N s/m per sleeper
      load_offsets: [-0.9, -0.3, 0.3, 0.9]   # m, four equal load points per sleeper
      support_band: [10.0, 100.0]  # Hz, keq/ceq averaged over this band
      equivalent_stiffness: 0.0    # N/m; 0 = computed from the ground model (Eq. 3)
      equivalent_damping: 0.0      # N s/m; 0 = computed from the ground model
    track:                         # Table 2: both rails as one Euler-Bernoulli beam
      bending_stiffness: 1.26e+7   # N m^2
      rail_mass: 120.0             # kg/m
      pad_stiffness: 2.1e+8        # N/m
      pad_damping: 1.84e+4         # N s/m
      pad_rotational_stiffness: 3.9375e+5   # N m/rad = kp (0.15 m)^2 / 12; not in the paper (track.py)
      sleeper_mass: 294.0          # kg
      sleeper_spacing: 0.6         # m
      n_bays: 60                   # circular track
      elements_per_bay: 4
      mode_cutoff: 3000.0          # Hz
      bay_lengths: []              # m, [] = uniform spacing
    vehicle:                       # Table 3
      name: passenger
      axle_positions: [0.0, 2.6, 7.0, 9.6]     # m
      axle_loads: [108.3e+3, 108.3e+3, 108.3e+3, 108.3e+3]   # N
      length: 23.0                 # m, band levels averaged over length / speed
      wheelset_mass: 1200.0        # kg
      contact_stiffness: 2.42e+9   # N/m, linearised Hertz, two wheels
      contact: linear              # linear | hertz
    simulation:
      speed: 25.0                  # m/s
      laps: 4
      sample_rate: 1000.0          # Hz
    unevenness:
      seed: 1
      wavelengths: []              # m; [] = the documented default spectrum
      levels: []                   # dB re 1 um
    receivers:
      names: [geophone_00m, geophone_08m, geophone_16m, geophone_32m]
      x: [0.0, 0.0, 0.0, 0.0]      # m, mid-section
      y: [0.0, 8.0, 16.0, 32.0]    # m from the track centre line
      z: [0.0, 0.0, 0.0, 0.0]      # m, ground surface
    analysis:
      excitations: [smooth, unevenness, total]
      smooth_window: hann          # section 7.2: Hann for the smooth track
      rough_window: tukey          # Tukey 60 % flat for unevenness and total
      tukey_flat_fraction: 0.6
      band_min: 1.0                # Hz (nominal)
      band_max: 250.0              # Hz (nominal)
      averaging: passage           # band levels averaged over train length / speed
      reference_velocity: 1.0e-9   # m/s
      running_interval: 0.0        # s, 0 = no running bands
    stream:
      excitation: total            # what a sensor sees
      block_length: 100            # samples per block (0.1 s at 1 kHz)
      real_time_factor: 1.0        # 1.0 = live pace; 0 = as fast as consumers keep up
      passes: 1                    # 0 = until stopped
      pass_interval: 1.0           # s of simulated time between pass-bys
      publish_clock: false
      drop_block: -1               # fault injection for tests only
    assessment:                    # to the standards (railvib_ros.analysis.assessment), alarms
      kb_range: building           # DIN 45669-1 band limitation 1-80 Hz (rail: 4-315 Hz)
      area_category: 4             # DIN 4150-2 Table 1: residential
      period: day                  # day 06-22 h | night 22-06 h
      source: rail                 # DIN 4150-2 6.5.3.4: surface railway
      trains_per_period: 0         # 0 = KB_FTr not rated
      building_class: 2            # DIN 4150-3 Table 1: dwellings
      fta_category: 2              # FTA 2018 Table 6-3: residential
      fta_events: frequent         # > 70 events per day
      alarm_kb_fmax: 0.0           # WARN above; 0 = A_u
      alarm_kb_fti_night: 0.6      # WARN at night above
      alarm_ppv_fraction: 1.0      # ERROR above this fraction of the DIN 4150-3 line
