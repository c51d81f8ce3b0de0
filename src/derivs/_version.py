"""The version of derivs (one place, read by the package and its files' provenance)."""

__version__ = "0.1.0"
