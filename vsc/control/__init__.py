"""vsc.control."""
