"""Verification: identities, cross-checks against independent implementations.

Checks return :class:`CheckResult` records; the CLI prints them.
"""

from .checks import CheckResult
from .numpy_oracle import FamilyOracle, NumpyClosedLoop

__all__ = ["CheckResult", "FamilyOracle", "NumpyClosedLoop"]
