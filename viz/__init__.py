"""viz package: the Rerun front end of a run, a consumer of its telemetry (telemetry/).

process              `python -m viz.process`: rings -> Rerun (live viewer, recording.rrd)
entities             ring column -> entity path / legend name (with units)
derived              signals computed from the rows (bus rates, events, drive state names)
blueprint            the default viewer layout (live window / whole run)
multi                one recording comparing several controllers
rrd_read             read a .rrd back with Rerun's own reader
view                 open a run's recording in the viewer
"""
