"""The closed loop: wiring plant, world and laws once per control step, and its preallocated recorder."""
