# A speed loop at 1 kHz, the common rate over a real classical CAN bus. (The software-emulated vcan
# guest cannot keep 1 kHz: its plant tick takes ~1.2 ms; tests/pair/test_vcan_pair.py runs this at
# 4 ms.) The tuned gains are for 10 kHz: at Ts = 1 ms the reaching rate k·Ts and the ESO's
# ω_o·Ts must be smaller, so this case retunes the integral SMC's λ, k, ε (the rest of the law:
# the tuned set's). Measured in lockstep: rise 7.8 ms, overshoot 3.0 %, dip 159 r/min at the
# 1.2 N·m step, recovery 26 ms; at a 4 ms period it still holds (overshoot 45 %, dip 235 r/min).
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
  gains: {base: tuned, lam: 40.0, k: 50.0, eps: 100.0}
  eso: {enabled: true, bandwidth: 300.0}
