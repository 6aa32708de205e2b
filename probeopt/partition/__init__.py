"""probeopt.partition."""
