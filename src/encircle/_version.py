"""The version of encircle (one place; the package metadata reads it)."""

__all__ = ["__version__"]

__version__ = "0.1.0"
