# Fig. 10 on the running loop: a stepped sine of 0.5 N (the paper reproduction's small-signal
# amplitude) around F_S,set = 1570.796 N (50 bar set pressure, 1 bar = 31.416 N), with mu and
# the geometry constant. The demand holds 50 bar for 0.3 s (the step from released settles in
# about 40 ms), then runs one sine per frequency, 5-250 Hz, back to back. Each sine lasts a
# whole number of periods: the discard (2 periods, at least 50 ms) plus the measurement (4
# periods, at least 50 ms) of `brake_analysis::experiments::bode_point`, so `brake_analysis bag`
# finds the same windows in a recorded run. A sine is switched off by a second one of opposite
# amplitude started a whole number of periods later, which cancels it exactly. Periods are
# exact decimals (f = 2^a 5^b Hz) so the start times in this file are exact. 5.1 s simulated.
name: sweep_50bar
description: stepped-sine sweep 5-250 Hz, 0.5 N around 50 bar set pressure (fig. 10)
duration: 5.1           # [s]
record_period: 0.0005   # [s]
friction: {constant: {value: 0.38}}
demand:                 # F_S,set [N]
  sum:
    - constant: {value: 1570.796}
    - sinusoid: {offset: 0.0, amplitude: 0.5, frequency: 5.0, start_time: 0.3}   # 6 periods
    - sinusoid: {offset: 0.0, amplitude: -0.5, frequency: 5.0, start_time: 1.5}
    - sinusoid: {offset: 0.0, amplitude: 0.5, frequency: 8.0, start_time: 1.5}   # 6 periods
    - sinusoid: {offset: 0.0, amplitude: -0.5, frequency: 8.0, start_time: 2.25}
    - sinusoid: {offset: 0.0, amplitude: 0.5, frequency: 10.0, start_time: 2.25}   # 6 periods
    - sinusoid: {offset: 0.0, amplitude: -0.5, frequency: 10.0, start_time: 2.85}
    - sinusoid: {offset: 0.0, amplitude: 0.5, frequency: 16.0, start_time: 2.85}   # 6 periods
    - sinusoid: {offset: 0.0, amplitude: -0.5, frequency: 16.0, start_time: 3.225}
    - sinusoid: {offset: 0.0, amplitude: 0.5, frequency: 20.0, start_time: 3.225}   # 6 periods
    - sinusoid: {offset: 0.0, amplitude: -0.5, frequency: 20.0, start_time: 3.525}
    - sinusoid: {offset: 0.0, amplitude: 0.5, frequency: 25.0, start_time: 3.525}   # 6 periods
    - sinusoid: {offset: 0.0, amplitude: -0.5, frequency: 25.0, start_time: 3.765}
    - sinusoid: {offset: 0.0, amplitude: 0.5, frequency: 32.0, start_time: 3.765}   # 6 periods
    - sinusoid: {offset: 0.0, amplitude: -0.5, frequency: 32.0, start_time: 3.9525}
    - sinusoid: {offset: 0.0, amplitude: 0.5, frequency: 40.0, start_time: 3.9525}   # 6 periods
    - sinusoid: {offset: 0.0, amplitude: -0.5, frequency: 40.0, start_time: 4.1025}
    - sinusoid: {offset: 0.0, amplitude: 0.5, frequency: 50.0, start_time: 4.1025}   # 7 periods
    - sinusoid: {offset: 0.0, amplitude: -0.5, frequency: 50.0, start_time: 4.2425}
    - sinusoid: {offset: 0.0, amplitude: 0.5, frequency: 64.0, start_time: 4.2425}   # 8 periods
    - sinusoid: {offset: 0.0, amplitude: -0.5, frequency: 64.0, start_time: 4.3675}
    - sinusoid: {offset: 0.0, amplitude: 0.5, frequency: 80.0, start_time: 4.3675}   # 8 periods
    - sinusoid: {offset: 0.0, amplitude: -0.5, frequency: 80.0, start_time: 4.4675}
    - sinusoid: {offset: 0.0, amplitude: 0.5, frequency: 100.0, start_time: 4.4675}   # 10 periods
    - sinusoid: {offset: 0.0, amplitude: -0.5, frequency: 100.0, start_time: 4.5675}
    - sinusoid: {offset: 0.0, amplitude: 0.5, frequency: 125.0, start_time: 4.5675}   # 14 periods
    - sinusoid: {offset: 0.0, amplitude: -0.5, frequency: 125.0, start_time: 4.6795}
    - sinusoid: {offset: 0.0, amplitude: 0.5, frequency: 160.0, start_time: 4.6795}   # 16 periods
    - sinusoid: {offset: 0.0, amplitude: -0.5, frequency: 160.0, start_time: 4.7795}
    - sinusoid: {offset: 0.0, amplitude: 0.5, frequency: 200.0, start_time: 4.7795}   # 20 periods
    - sinusoid: {offset: 0.0, amplitude: -0.5, frequency: 200.0, start_time: 4.8795}
    - sinusoid: {offset: 0.0, amplitude: 0.5, frequency: 250.0, start_time: 4.8795}   # 26 periods
    - sinusoid: {offset: 0.0, amplitude: -0.5, frequency: 250.0, start_time: 4.9835}
