"""Analysis of what a run recorded: benchmark indices and their bounds, deadline statistics, the
machine's timing floor, and the run's summaries."""
