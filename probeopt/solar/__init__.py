"""probeopt.solar."""
