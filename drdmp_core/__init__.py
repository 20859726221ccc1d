"""drdmp_core: dimensionality-reduced Dynamic Movement Primitives, ROS-free.

Implements Colomé & Torras, "Dimensionality Reduction for Dynamic Movement Primitives and
Application to Bimanual Manipulation of Clothes", IEEE T-RO 2018: DMPs (Eqs. 1-2), coordination
matrices (Eqs. 5-26), episodic REPS (Eqs. 3-4) and the paper's three experiments.
"""

from drdmp_core._version import __version__

__all__ = ["__version__"]
