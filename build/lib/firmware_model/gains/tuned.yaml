# This project's gains for the paper's six laws under the ±10 A and Vdc/√3 limits (the laws and
# their readings are those of the paper set; the options that earned these figures, boundary
# layers, anti-windup, integral separation and the ė filter, are on where a law has them).
# Found by CMA-ES (Optuna 5.1, seed 1, 200 trials; 300 for FOSMC) over each law's gains in lockstep
# on paper_nodist and paper_dist, minimising the sum over both scenarios of
#   ISE/ISE_bound + IAE/IAE_bound (whole run, r/min) + 0.5·overshoot[%] + 2·max(0, overshoot − 2)
#   + steady-state total variation of iq* [A/s]/1000,
# then rounded to 4 significant digits. README "The paper's controllers" gives the figures.
conventional: {eps: 121.2, k: 797.9, a: 0.684, b: 0.2159, phi: 0, units: si}
integral: {lam: 846.7, eps: 466.8, k: 194, a: 0.2805, b: 0.2876, phi: 2.718, e_int: 1.13, anti_windup: true, units: si}
terminal: {c: 1803, alpha: 0.8365, k: 2.711e+04, delta_e: 1.478, sat: continuous, edot: difference, tau_d: 7.969e-05, anti_windup: true, units: si}
fractional: {kp: 4.634, ki: 1.327, kd: 0.0001936, alpha: 0.7209, beta: 0.5365, w: 279, ks: 175.4, memory: 256, form: printed, phi: 0.04836, anti_windup: true}
adaptive: {c: 1274, eta1: 11.6, eta2: 0.1194, eta3: 1.57e+04, omega_r: 4.994e+04, H: 3.383e+05, gain_law: static, switching: printed, edot: difference, tau_d: 2.565e-05, phi: 26.59, anti_windup: true}
super_twisting: {c: 1646, k1: 167, k2: 8232, phi: 8.69e+04, edot: difference, tau_d: 4.034e-05, anti_windup: true, units: si}
