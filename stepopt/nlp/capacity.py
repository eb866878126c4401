"""Capacity of a prebuilt footstep NLP: what its structure can hold.

A problem's structure is fixed by its capacity, never by the request: the number of
step slots ``N`` (a plan of ``n ≤ N`` steps parks the rest), the obstacle slots
``K`` of each step (the ``K`` obstacles nearest to that step are put there, each a rounded
convex polygon of at most ``M`` vertices), and the bar slots ``B`` (bars being crossed).
A goal that moves, obstacles that move, appear or disappear, a bar crossing that starts
or ends, committed steps and pinned steps only change parameters and bounds, so one
compiled solver per capacity serves every request that fits.
"""

from __future__ import annotations

from dataclasses import dataclass

from stepopt.errors import InfeasibleError


@dataclass(frozen=True)
class Capacity:
    """Structure of one prebuilt NLP.

    Attributes:
        steps: Step slots ``N``.
        obstacles: Obstacle slots ``K`` per step.
        vertices: Vertices ``M ≥ 3`` of an obstacle slot (a polygon with more is split into pieces).
        bars: Bar slots ``B`` (bars crossed by the plan, a side constraint on every step).
        pins: Pin slots (steps held at a pose, Algorithm 1: two per crossed bar).
    """

    steps: int
    obstacles: int = 4
    vertices: int = 4
    bars: int = 2
    pins: int = 4

    def __post_init__(self) -> None:
        if self.steps < 2 or self.obstacles < 0 or self.vertices < 2 or self.bars < 0:
            raise ValueError(f"capacity {self}: needs steps >= 2, vertices >= 2, obstacles and bars >= 0")

    @property
    def slot_size(self) -> int:
        """Parameters of one obstacle slot: vertices and their weights, axes and theirs, radius (``8M + 1``)."""
        return 8 * self.vertices + 1

    @property
    def name(self) -> str:
        """Short name, e.g. ``n24k4m8b2``."""
        return f"n{self.steps}k{self.obstacles}m{self.vertices}b{self.bars}p{self.pins}"


@dataclass(frozen=True)
class CapacityClasses:
    """The few capacities prebuilt per robot and config (a request takes the smallest that fits).

    Attributes:
        steps: Step-slot classes, increasing.
        obstacles: Obstacle slots per step.
        vertices: Vertices per obstacle slot.
        bars: Bar slots.
    """

    steps: tuple[int, ...] = (12, 24, 40)
    obstacles: int = 4
    vertices: int = 4
    bars: int = 2

    def of(self, n: int) -> Capacity:
        """The capacity of ``n`` step slots in these classes."""
        return Capacity(n, self.obstacles, self.vertices, self.bars, 2 * self.bars)

    def all(self) -> tuple[Capacity, ...]:
        """Every capacity of the classes."""
        return tuple(self.of(n) for n in self.steps)

    def for_steps(self, n: int, n_bars: int = 0) -> Capacity:
        """The smallest capacity with at least ``n`` step slots.

        Raises:
            InfeasibleError: more steps or bars than the largest class holds.
        """
        if n_bars > self.bars:
            raise InfeasibleError(
                f"the plan crosses {n_bars} bars; the planner holds at most {self.bars} "
                "(PlannerConfig.capacity.bars): plan to an intermediate goal"
            )
        for s in self.steps:
            if n <= s:
                return self.of(s)
        raise InfeasibleError(
            f"{n} steps needed; the planner holds at most {self.steps[-1]} "
            "(PlannerConfig.capacity.steps): give an intermediate goal"
        )
