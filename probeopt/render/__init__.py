"""probeopt.render."""
