"""The plant's physics: PMSM in dq, the drive's current loop, the inverter limit, load, sensors.

Nothing here knows about scenarios, buses or wall-clock time: every block is built from the frozen
parameter dataclasses of :mod:`emulator.physics.params`, and ``Plant`` steps one tick at a time
("compute output, then update"). The run layer fills the parameters (emulator/run/adapt.py).
"""
