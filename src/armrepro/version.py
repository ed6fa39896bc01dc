"""The version of the armrepro package (one place; imports nothing)."""

__version__ = "0.1.0"
