"""probeopt.optimize."""
