"""Bundled study files (``vsc sweep NAME``)."""
