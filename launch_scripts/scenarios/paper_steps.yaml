# Fig. 9a: steps between released, 10, 50 and 100 bar set pressure (F_S,set = p_set A_valve,
# A_valve = pi (10 mm)^2, so 1 bar = 31.416 N). The zero demand before the step from
# released to 100 bar lasts 2.5 s: a release takes about 2 s, so that step starts from a
# fully released brake.
name: paper_steps
description: step responses of fig. 9a
duration: 4.30          # [s]
record_period: 0.0005   # [s]
demand:                 # F_S,set [N]
  steps:
    points: [[0.0, 0.0], [0.05, 314.159], [0.30, 1570.796], [0.55, 3141.593], [0.80, 1570.796],
             [1.05, 314.159], [1.30, 0.0], [3.80, 3141.593], [4.05, 0.0]]
friction: {constant: {value: 0.38}}
