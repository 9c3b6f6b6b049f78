"""mcc_drake: whole-body multi-contact control of humanoids with distributed tactile sensors.

Implements Murooka et al., "Whole-Body Multi-Contact Motion Control for Humanoid Robots Based
on Distributed Tactile Sensors", RA-L 2024, as a Drake systems diagram.
"""

from mcc_drake.errors import MccError

__version__ = "0.1.0"
__all__ = ["MccError", "__version__"]
