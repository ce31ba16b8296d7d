"""skporo: large-deformation poroelastic flow across permeable interfaces.

Reference implementation of Costanzo, Jannesari, Ghitti, "Poroelastic flow across a
permeable interface" on scikit-fem. SI units throughout.
"""

from __future__ import annotations

__version__ = "0.1.0"
