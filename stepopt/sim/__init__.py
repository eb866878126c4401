"""Simulation of the walking robot in PyBullet.

Modules, one concept each:

- ``world``: the PyBullet world of a scene (floor with pits, bars, boxes, robot)
- ``measurement``: what the robot's sensors tell (pose, joints, soles, ZMP, falls)
- ``events``: scripted scene changes (a goal or an obstacle moved at time t)
- ``summary``: the summary of a run, computed from the measurements
- ``grasp``: the grasp of a hand goal inside the loop (:class:`GraspPhase`)
- ``runner``: the closed loop planner → pattern generator → controller → PyBullet
"""
