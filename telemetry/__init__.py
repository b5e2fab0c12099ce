"""telemetry package: what the nodes write and every reader of a run reads, apart from any viewer.

ring.TelemetryRing   shared-memory ring the real-time loops write (one row per tick)
signals              the one declaration of every telemetry signal: column, unit, entity path,
                     label, style, the name it is stored under in signals.parquet
"""
