# A speed loop at 1 kHz, the common rate over a real classical CAN bus. (The software-emulated vcan
# guest cannot keep 1 kHz: its plant tick takes ~1.2 ms; tests/pair/test_vcan_pair.py runs this at
# 4 ms.) The default gains are tuned for 10 kHz: at Ts = 1 ms the reaching rate k·Ts and the ESO's
# ω_o·Ts must be smaller, so this case retunes the integral SMC
# (measured in lockstep: rise 5.8 ms, overshoot 3.6 %, dip 137 r/min at the 1.2 N·m step, recovery 19 ms).
name: speed_loop_1ms
description: paper_dist at a 1 ms control period (RK4 substep stays 10 us), integral SMC retuned for 1 kHz
duration: 1.0
control_period: 1.0e-3
reference:
  steps:
    - {t: 0.0, rpm: 700.0}
load:
  steps:
    - {t: 0.2, torque: 1.2}
    - {t: 0.6, torque: 0.0}
controller:
  name: integral
  gains: {k: 200.0, eps: 50.0, lam: 30.0}
  eso: {enabled: true, bandwidth: 300.0}
