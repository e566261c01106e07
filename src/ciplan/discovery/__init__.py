"""Stage MD, motion discovery (paper Sec. V-A)."""

from ciplan.discovery.problem import DiscoveryProblem, DiscoveryResult, discover

__all__ = ["DiscoveryProblem", "DiscoveryResult", "discover"]
