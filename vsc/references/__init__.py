"""vsc.references."""
