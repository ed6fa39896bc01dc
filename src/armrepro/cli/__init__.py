"""What the command lines share before a config is composed.

* :mod:`.overrides`: command-line overrides checked before Hydra runs (an unknown key or group choice
  gets a "did you mean");
* :mod:`.primary`: the top-level defaults of ``conf/config.yaml``, for commands that compose no config.

Light (no torch), and imports nothing itself.
"""
