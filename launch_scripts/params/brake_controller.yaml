# Parameters of the brake_controller node (ROS 2 parameter file). SI units throughout.
# `open_loop` (calibration of the conventional baseline) defaults to the plant defaults.
brake_controller:
  ros__parameters:
    mode: hydromechanical                  # or open_loop (conventional brake baseline)
    spool:
      moving_mass: 0.37                    # m_v [kg]
      spring_stiffness: 5.2e5              # c_f [N/m] (520 N/mm)
      damping: 1650.0                      # d [N s/m]
      stroke: 5.0e-4                       # end stops at +-stroke [m]
      set_piston_diameter: 0.02            # A_valve piston [m]
      release_bias_force: 10.0             # [N] towards the tank edge
      bias_compensation: true              # pilot adds the bias back for positive demands
      max_set_pressure: 1.5e7              # pilot limit [Pa]
