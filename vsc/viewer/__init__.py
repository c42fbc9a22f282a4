"""vsc.viewer."""
