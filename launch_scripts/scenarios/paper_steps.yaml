# Fig. 9a: steps between released, 10, 50 and 100 bar set pressure (F_S,set = p_set A_valve,
# A_valve = pi (10 mm)^2, so 1 bar = 31.416 N).
name: paper_steps
description: step responses of fig. 9a
duration: 2.05          # [s]
record_period: 0.0005   # [s]
demand:                 # F_S,set [N]
  steps:
    points: [[0.0, 0.0], [0.05, 314.159], [0.30, 1570.796], [0.55, 3141.593], [0.80, 1570.796],
             [1.05, 314.159], [1.30, 0.0], [1.55, 3141.593], [1.80, 0.0]]
friction: {constant: {value: 0.38}}
