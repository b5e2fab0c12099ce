"""emulator: the plant side of the pair and everything around the nodes.

Rooms, bottom up: ``physics`` (the plant's model, numpy/numba only), ``runtime`` (pacing, process
set-up, shared memory, the node runner), ``nodes`` (the plant node, the scripted source),
``analysis`` (metrics, timing statistics, the floor, summaries), ``run`` (scenarios, the host,
lockstep, replay, the run folder), ``bench`` (the paper's benchmark) and ``cli``.
"""
