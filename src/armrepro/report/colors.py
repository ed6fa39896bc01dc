"""Colours shared by the report's figures and the reach animation (one definition each)."""

#: The target circle: Fig 5 of the report and the replay GIF (``armrepro.controllers.animation``).
TARGET_COLOR = "#2ca02c"
TARGET_EDGE_COLOR = "#1b6e1b"

__all__ = ["TARGET_COLOR", "TARGET_EDGE_COLOR"]
