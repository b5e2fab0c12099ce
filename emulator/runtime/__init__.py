"""The real-time runtime: pacing and process set-up, CPU isolation, the run's small shared-memory
blocks, the node protocol, the one tick loop, the frame loop, the rehearsal and the node runner."""
