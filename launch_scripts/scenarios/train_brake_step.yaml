# A train brake step (brake_launch --train): every unit is released, then at 0.5 s the
# train's brake command asks 50 bar of set pressure (F_S,set = 1570.8 N) of every caliper.
# From 1 s each unit's mu falls from 0.38 to 0.30 over 4 s (pads heating up), with a
# random walk of its own on top (reseeded per unit: no two calipers see the same rail).
# The closed loop should hold every unit's F_S on its demand while its mu moves.
name: train_brake_step
duration: 6.0
record_period: 0.002
demand: {step: {time: 0.5, before: 0.0, after: 1570.796}}
friction:
  sum:
    - {ramp: {start_time: 1.0, duration: 4.0, from: 0.38, to: 0.30}}
    - {random_walk: {initial: 0.0, sigma: 0.004, sample_period: 0.05, min: -0.02, max: 0.02, seed: 17}}
