"""Applications: the command line and the benchmark."""
