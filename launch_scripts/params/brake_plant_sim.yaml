# Parameters of the brake_plant_sim node (ROS 2 parameter file). SI units throughout.
# These are the built-in defaults (docs/model.md, "Default parameter set"); a test keeps
# them equal.
brake_plant_sim:
  ros__parameters:
    hydraulics:
      supply_pressure: 1.0e7               # p_supply [Pa] (100 bar)
      tank_pressure: 0.0                   # p_tank [Pa]
      oil_density: 870.0                   # rho [kg/m^3]
      bulk_modulus: 8.0e8                  # beta_eff [Pa]
      dead_volume: 8.0e-5                  # V0 [m^3] (80 cm^3)
      leakage_coefficient: 2.0e-13         # K_lecp [m^3/(s Pa)]
      laminar_transition_pressure: 2.0e4   # [Pa] (0.2 bar)
      throttle_diameter: 3.0e-4            # damping throttle [m]
      throttle_discharge_coefficient: 0.7  # [1]
    metering_edges:
      discharge_coefficient: 0.61          # Cd [1]
      supply_edge_width: 3.5e-3            # edge 1 width [m]
      tank_edge_width: 5.0e-3              # edge 2 width [m]
      supply_edge_underlap: 1.5e-5         # [m]; negative = overlap
      tank_edge_underlap: 1.5e-5           # [m]
    caliper:
      piston_diameter: 0.08                # [m]
      piston_mass: 1.5                     # [kg]
      piston_friction: 2000.0              # d_x [N s/m]
      running_clearance: 5.0e-4            # [m]
      return_spring_stiffness: 2.0e5       # [N/m]
      return_spring_preload: 200.0         # [N] at the rear stop (0.4 bar): a release ends in ~1.6 s
      pad_stiffness: 4.0e7                 # pads + disc [N/m] (40 kN/mm)
      pad_damping: 1.5e4                   # [N s/m]
      stop_stiffness: 4.0e7                # rear stop [N/m]
      stop_damping: 1.5e4                  # [N s/m]
      pad_count: 2.0                       # [1]
    linkage:                               # bogie frame [m], disc centre at the origin
      pivot: [0.29, -0.04]
      pad_centre: [0.247, 0.0]
      arm_caliper_joint: [0.5, 0.25]
      arm_bogie_joint: [0.375, 0.4665063509461097]
    disc:
      mode: constant_speed                 # or inertia (test rig)
      initial_angular_velocity: 50.0       # [rad/s]; < 0 backward travel
      inertia: 60.0                        # [kg m^2] (inertia mode)
      wheel_radius: 0.46                   # [m]
      stick_speed: 0.05                    # [rad/s]; below it the pads stick
      static_friction_ratio: 1.1           # [1] break-away over sliding mu
      heat_capacity: 36800.0               # [J/K]
      heat_transfer: 40.0                  # [W/K]
      ambient_temperature: 293.15          # [K]
      initial_temperature: 293.15          # [K]
    integration:
      step: 5.0e-5                         # exchange period [s]
      substeps: 1                          # RK4 steps per period
