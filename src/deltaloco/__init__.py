"""deltaloco: terrain-aware quadruped locomotion with the DELTA terrain encoder."""

__version__ = "0.1.0"
