"""Analysis: metrics and run summaries, pure functions of recorded arrays."""
