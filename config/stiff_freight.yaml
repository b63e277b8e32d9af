# Freight axle spacing on the stiff ground at 25 m/s. Unlisted parameters: soft_passenger.yaml.
/**:
  ros__parameters:
    scenario:
      name: stiff_freight
      description: "Stiff ground, freight axle spacing, 25 m/s"
    ground:
      cp: [500.0, 700.0]
      cs: [250.0, 350.0]
    vehicle:
      name: freight
      axle_positions: [0.0, 1.8, 6.0, 7.8]
      axle_loads: [100.0e+3, 100.0e+3, 100.0e+3, 100.0e+3]
