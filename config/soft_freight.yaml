# Freight axle spacing (section 8.2): bogie wheelbase 1.8 m, 4.2 m between axles 2 and 3,
# 100 kN axle load, on the soft ground at 25 m/s. Unlisted parameters: soft_passenger.yaml.
/**:
  ros__parameters:
    scenario:
      name: soft_freight
      description: "Soft ground, freight axle spacing, 25 m/s"
    vehicle:
      name: freight
      axle_positions: [0.0, 1.8, 6.0, 7.8]
      axle_loads: [100.0e+3, 100.0e+3, 100.0e+3, 100.0e+3]
