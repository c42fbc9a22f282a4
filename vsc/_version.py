"""The version of vsc (one place: the package, the wheel and every written file read it)."""

__version__ = "0.1.0"
