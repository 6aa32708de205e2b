"""probeopt.prt."""
