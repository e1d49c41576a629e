"""Ego agents and the ``roundabout`` command line (imports no torch at package import)."""
