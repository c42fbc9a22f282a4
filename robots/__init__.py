"""Bundled robot descriptions (URDF and variable-stiffness parameter files)."""
