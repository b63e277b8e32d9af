# Stiff ground (Table 1), otherwise the reference case. Parameters not listed take the
# defaults of railvib_ros.config.PARAMETERS, which are those of soft_passenger.yaml.
/**:
  ros__parameters:
    scenario:
      name: stiff_passenger
      description: "Stiff ground, passenger vehicle, 25 m/s"
    ground:
      thickness: [3.0]
      cp: [500.0, 700.0]
      cs: [250.0, 350.0]
      density: [1800.0, 2000.0]
      loss_factor: [0.1, 0.1]
