"""Sinks outside the loop: the run directory, the Rerun recording, figures, progress lines."""
