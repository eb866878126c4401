"""Footsteps as virtual links: the step type, reachability bounds, the chain, initial sequences."""

from stepopt.footsteps.step import Footstep, Side, other_side, side_sign

__all__ = ["Footstep", "Side", "other_side", "side_sign"]
