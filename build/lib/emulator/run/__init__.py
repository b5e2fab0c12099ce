"""The run layer: scenarios and their adapter to each block, the host (orchestrator, its bus end),
the node processes' entry, lockstep, replay, and turning a run into its folder."""
