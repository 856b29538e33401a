# Fig. 9b: mu falls 0.38 -> 0.28 over 5 s at 50 bar set pressure.
name: mu_ramp_50bar
duration: 6.5
record_period: 0.002
demand: {constant: {value: 1570.796}}
friction: {ramp: {start_time: 0.5, duration: 5.0, from: 0.38, to: 0.28}}
