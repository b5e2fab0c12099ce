# The reading the paper leaves open: its CSMC text speaks of a bias that persists after 0.6 s, as if
# the 1.2 N·m load were not removed at 0.6 s but reversed. The same step, +1.2 N·m from 0.2 s,
# -1.2 N·m from 0.6 s to the end.
name: paper_dist_reversed
description: step 0 -> 700 r/min at t = 0; T_L = +1.2 N·m from 0.2 s, -1.2 N·m from 0.6 s
duration: 1.0
control_period: 1.0e-4
motor: {R: 0.9, L: 8.5e-3, psi_f: 0.175, p: 4, J: 2.8e-4, B: 1.5e-4}
# watchdog: 10 ticks (1 ms) without a valid command -> safe; this VM stalls > 1 ms now and then, so
# the host re-enables the drive 20 ms after a trip (every trip and re-enable is in timing.json)
drive: {Vdc: 300.0, i_max: 10.0, current_bandwidth_hz: 1000.0, watchdog_ticks: 10, host_reenable_ms: 20.0}
reference:
  steps:
    - {t: 0.0, rpm: 700.0}
load:
  steps:
    - {t: 0.2, torque: 1.2}
    - {t: 0.6, torque: -1.2}
controller:
  name: super_twisting
  gains: tuned  # or paper: the paper's Table tab:ctrl_tuning_values (pmsm-hil run --gains paper)
  eso: {enabled: true, bandwidth: 1000.0}
