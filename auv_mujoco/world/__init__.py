"""The world around the fleet: leaders' paths, ocean disturbances, currents, the communication graph."""
