"""Packaged configuration files (installed as ``seatctl.configs``)."""
