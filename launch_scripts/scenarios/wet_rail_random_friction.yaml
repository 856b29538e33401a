# Braking at 60 bar while mu wanders (seeded random walk) and the suspension and the
# support arm move: the closed loop should hold F_S while p follows 1/mu.
name: wet_rail_random_friction
duration: 4.0
record_period: 0.002
demand: {ramp: {start_time: 0.0, duration: 0.3, from: 0.0, to: 1884.956}}
friction:
  random_walk: {initial: 0.36, sigma: 0.05, sample_period: 0.01, min: 0.25, max: 0.42, seed: 2026}
suspension_travel:
  sinusoid: {offset: 0.0, amplitude: 0.006, frequency: 1.5}
arm_length_change:
  piecewise: {points: [[0.0, 0.0], [2.0, 0.004], [4.0, -0.002]]}
