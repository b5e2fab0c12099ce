# Gains found by pmsm-hil tune (Optuna 5.1.0, sampler cmaes, lockstep runs on Dask) on
# paper_nodist, paper_dist, minimising the cost 'paper':
#   Σ over scenarios of 1·ise + 1·iae + 2·overshoot + 1·chatter + 0.1·limit (overshoot allowance 2 %, chatter scale 1000 A/s)
# (emulator/study/cost.py). Each controller's command and its cost beside the start's and the paper's:
# tune conventional: pmsm-hil tune conventional --trials 400 --seed 1 --sampler cmaes --start paper --cost paper --scenarios paper_nodist,paper_dist --batch 8 -> cost 6.091 (start 56.91, paper 56.91)
# tune integral: pmsm-hil tune integral --trials 400 --seed 1 --sampler cmaes --start paper --cost paper --scenarios paper_nodist,paper_dist --batch 8 --fix anti_windup=true -> cost 6.185 (start 59.3, paper 59.3)
# tune terminal: pmsm-hil tune terminal --trials 400 --seed 1 --sampler cmaes --start paper --cost paper --scenarios paper_nodist,paper_dist --batch 8 --fix anti_windup=true -> cost 6.094 (start 567.5, paper 567.5)
# tune fractional: pmsm-hil tune fractional --trials 400 --seed 1 --sampler cmaes --start paper --cost paper --scenarios paper_nodist,paper_dist --batch 8 --fix anti_windup=true -> cost 6.19 (start 91.38, paper 91.38)
# tune adaptive: pmsm-hil tune adaptive --trials 400 --seed 1 --sampler cmaes --start paper --cost paper --scenarios paper_nodist,paper_dist --batch 8 --fix anti_windup=true -> cost 6.187 (start 260.2, paper 260.2)
# tune super_twisting: pmsm-hil tune super_twisting --trials 400 --seed 1 --sampler cmaes --start paper --cost paper --scenarios paper_nodist,paper_dist --batch 8 --fix anti_windup=true -> cost 6.253 (start 248.4, paper 248.4)
conventional: {eps: 3756.27, k: 81.7657, a: 0.581466, b: 0.487835, phi: 0.286991, units: si}
integral: {lam: 1723.95, eps: 149.512, k: 0.174984, a: 0.77184, b: 0.665779, phi: 0.4168, e_int: 0.0385088, anti_windup: true, units: si}
terminal: {c: 2822.06, alpha: 0.803393, k: 155.926, delta_e: 0.00397189, sat: continuous, edot: difference, tau_d: 2.14157e-05, anti_windup: true, units: si}
fractional: {kp: 16.6502, ki: 0.0709, kd: 0.000236521, alpha: 0.757623, beta: 0.705052, w: 94.7801, ks: 7.40404, memory: 10000, form: printed, phi: 0.27553, anti_windup: true}
adaptive: {c: 1755.72, eta1: 6.44628, eta2: 4.686, eta3: 0.182113, omega_r: 16.3231, H: 105.843, gain_law: static, switching: printed, edot: difference, tau_d: 0.000474297, phi: 0.218909, anti_windup: true}
super_twisting: {c: 2377.36, k1: 134.51, k2: 0.738373, phi: 44718.2, edot: difference, tau_d: 2.92146e-07, anti_windup: true, units: si}
