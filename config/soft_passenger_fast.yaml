# Speed study point (Table 4): the reference case at 50 m/s. Any speed 12.5-63 m/s of the
# paper's study is this file with simulation.speed changed (railvib_study table4 does it).
/**:
  ros__parameters:
    scenario:
      name: soft_passenger_fast
      description: "Soft ground, passenger vehicle, 50 m/s"
    simulation:
      speed: 50.0
