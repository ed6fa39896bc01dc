"""DVC pipeline stage entry points: python -m armrepro.stages.<name>."""
