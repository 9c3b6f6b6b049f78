"""Preview control planner (METHOD.md §2)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class PreviewControlConfig:
    # [s] preview horizon.
    horizon: float = 2.0
    # [s] control period of the planner.
    dt: float = 0.005
