"""The agent interface (an alias: it is defined beside the rollout that drives it, :mod:`jaxnav.sim.policy`)."""

from jaxnav.sim.policy import Carry, Params, Policy

__all__ = ["Carry", "Params", "Policy"]
