"""The workbench's version (one place)."""

__all__ = ["__version__"]

__version__ = "0.1.0"
