# The reference case with 16 geophones: a line at mid-section every 2 m from 0 to 30 m.
# Used by the streaming benchmark. Unlisted parameters: soft_passenger.yaml.
/**:
  ros__parameters:
    scenario:
      name: soft_passenger_16_receivers
      description: "Reference case, 16 receivers 0-30 m"
    receivers:
      names: [g00, g02, g04, g06, g08, g10, g12, g14, g16, g18, g20, g22, g24, g26, g28, g30]
      x: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      y: [0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0, 18.0, 20.0, 22.0, 24.0, 26.0,
          28.0, 30.0]
      z: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
