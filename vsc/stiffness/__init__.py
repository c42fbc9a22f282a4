"""vsc.stiffness."""
