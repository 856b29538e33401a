# The composed brake unit (brake_unit) as `brake_launch --train` runs it: plant and
# hydromechanical valve in one node, one container of units per core. Its model and law
# parameters take the names brake_plant_sim.yaml and brake_controller.yaml give them
# (caliper.pad_stiffness, spool.moving_mass, ...); those not set here are the built-in
# defaults that those two files list.
brake_unit:
  ros__parameters:
    integration:
      step: 1.0e-3                         # exchange period [s]: inputs sampled, states due
      substeps: 20                         # the loop itself: RK4 at 50 us, as in lockstep
    node:
      mode: real_time
      input_hold: first_order              # mu, dy, dx sent at 20 Hz reach the loop as ramps
      # Demand, mu, dy, dx older than this are stale [s]: four periods of the 20 Hz
      # exchange. The loop is closed in-process, so these inputs carry no delay margin;
      # at 50 ms (the split loop's default) the last-created units of a container
      # rejected the train's brake step for up to 0.4 s while the container started.
      max_input_age: 0.2
    unit:
      publish_rate: 100.0                  # brake_state, supporting_force, pressure [Hz]
      realtime:
        fifo_priority: 20                  # SCHED_FIFO loop threads (a warning if refused)
