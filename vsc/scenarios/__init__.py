"""vsc.scenarios."""
