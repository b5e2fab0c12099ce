"""Reliability: the hostile-but-fair user's cases, each with its expected outcome.

Where each case of the reliability review lives:

- **Bad input, one line and exit 2, nothing written** (test_hostile_input.py): values the firmware
  refuses (drive.i_max 500, motor.J 1e-9, controller.eso.bandwidth 0.5), nesting 5,000 deep, a
  1.1 MB file, a 5,000-character name, duplicate keys (top level and nested), ``R: true``,
  ``p: 4.0``, unsorted and empty reference steps, an empty file, non-UTF-8 bytes, malformed and
  duplicate-key YAML in ``--set``, a gain given as a boolean, a run shorter than 10 periods (the
  ``--lockstep --duration 1e-5`` case), ``/dev/zero`` for check and run, ``complexity --steps 0``;
  ``replay`` of an empty, truncated, column-less, row-less or missing signals.parquet — for
  ``check`` and ``run`` alike.
- **The output path, exit 4** (test_hostile_input.py): ``--out`` on a file, under /proc, on a
  read-only mount; a 3 MB disk for a run with its recording (what fits is written and whole, the
  rest named, nothing left in /dev/shm).
- **Short runs that crashed** (test_hostile_input.py): 1 ms and 20 ms real-time runs complete.
- **Verdicts that said "completed"** (test_run_verdicts.py): the viz SIGKILLed mid-run (recording
  rebuilt, said), the plant SIGTERMed mid-run (failed, exit 3), a controller stall past the end
  (drive off 80 %, terminated, counters kept, exit 1 — or 0 with ``--fail-on-faults never``),
  lockstep faults judged but not failing by default; fault-injected real-time runs read back whole
  by pyarrow, python-can's BLFReader and Rerun's reader.
- **Orphans** (test_orphans.py): the host SIGKILLed or hung up (nodes gone within 1 s, the viz
  after its recording), isolation left by a SIGKILLed host restored by ``pmsm-hil doctor``, the
  sockets of SIGKILLed nodes removed (live ones spared); also tests/plant/test_isolation.py.
- **The bus** (test_forged_frames.py, test_bus_guard.py): a SpeedFeedback 30,000 ahead, a
  CurrentFeedback of -10 A 9,000 ahead, random bytes as 0x120, an unsigned RunControl Stop and
  Disable (all rejected and counted, the motor keeps tracking, the run says it saw foreign
  frames); two runs started at once (own channels, neither sees the other); a channel another run
  holds (refused); a socket folder with mode 0777 or owned by another user (refused).
"""
