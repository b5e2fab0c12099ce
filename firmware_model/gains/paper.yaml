# The paper's gains: Table tab:ctrl_tuning_values of "Sliding-Mode Control Strategies for PMSM:
# Benchmarking and Comparative Simulation Study", verbatim, in SI units (e in rad/s).
# The table gives only the gains; every other parameter below is the most faithful reading of the
# printed law (firmware_model/laws.py, QFORMATS.md "Readings"): the discontinuous sgn (phi: 0),
# no anti-windup, no integral separation, no ė filter. The fractional memory N is not printed:
# the paper's sums run from t0, and N = 10000 samples (1 s) holds the whole of every shipped run;
# shorter memories move FOSMC's IAE by up to ±44 % (QFORMATS.md, "Grünwald–Letnikov memory").
conventional: {eps: 15, k: 5, a: 0.6, b: 0.8, phi: 0, units: si}
integral: {lam: 30, eps: 15, k: 5, a: 0.6, b: 0.8, phi: 0, e_int: 0, anti_windup: false, units: si}
terminal: {c: 20, alpha: 0.7, k: 10, delta_e: 0.02, sat: continuous, edot: difference, tau_d: 0, anti_windup: false, units: si}
fractional: {kp: 1.0, ki: 30, kd: 0.002, alpha: 0.8, beta: 0.7, w: 40, ks: 8, memory: 10000, form: printed, phi: 0, anti_windup: false}
adaptive: {c: 15, eta1: 2.0, eta2: 1.5, eta3: 0.2, omega_r: 1.0, H: 50, gain_law: static, switching: printed, edot: difference, tau_d: 0, phi: 0, anti_windup: false}
super_twisting: {c: 15, k1: 8, k2: 3, phi: 0, edot: difference, tau_d: 0, anti_windup: false, units: si}
