"""Verification: identities, cross-checks against independent implementations.

Checks return :class:`CheckResult` records; the CLI prints them.
"""

from .checks import CheckResult
from .numpy_oracle import DnismcoOracle, NumpyClosedLoop

__all__ = ["CheckResult", "DnismcoOracle", "NumpyClosedLoop"]
