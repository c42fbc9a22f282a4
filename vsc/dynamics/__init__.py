"""vsc.dynamics."""
