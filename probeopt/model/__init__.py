"""probeopt.model."""
