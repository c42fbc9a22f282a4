"""vsc.simulation."""
