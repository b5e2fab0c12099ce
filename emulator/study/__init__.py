"""Many lockstep runs on one engine: ``pmsm-hil tune`` (Optuna) and ``pmsm-hil sweep``, their
jobs spread over Dask distributed (a LocalCluster by default, or a cluster by address)."""
