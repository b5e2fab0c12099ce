"""viz package: telemetry rings and the Rerun visualisation of a run.

ring.TelemetryRing   shared-memory ring the real-time loops write (one row per tick)
process              `python -m viz.process`: rings -> Rerun (live viewer, recording.rrd)
entities             ring column -> entity path / legend name (with units)
blueprint            the default viewer layout (live window / whole run)
multi                one recording comparing several controllers
rrd_read             read a .rrd back with Rerun's own reader
view                 open a run's recording in the viewer
"""
