# The paper's first case: speed step 0 -> 700 r/min at t = 0, no load, 1 s.
# (The paper prints "700 rad/s"; that is unreachable with Vdc = 300 V: back-EMF 490 V > Vdc/sqrt(3).)
name: paper_nodist
description: step 0 -> 700 r/min (73.3 rad/s) at t = 0, no load torque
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
  steps: []
controller:
  name: super_twisting
  gains: tuned  # or paper: the paper's Table tab:ctrl_tuning_values (pmsm-hil run --gains paper)
  eso: {enabled: true, bandwidth: 1000.0}
