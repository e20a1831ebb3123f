"""Gymnasium environments of monocular-vision UAV guidance (Watanabe, Johnson and Calise 2007)."""

__version__ = "0.1.0"
