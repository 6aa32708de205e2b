"""probeopt.fabricate."""
