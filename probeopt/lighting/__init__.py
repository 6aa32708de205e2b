"""probeopt.lighting."""
