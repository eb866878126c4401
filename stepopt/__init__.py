"""stepopt: humanoid footstep planning with footsteps as virtual links.

The library holds no process, no network and no global state; the processes
live in ``services/``.
"""

__version__ = "0.1.0"
