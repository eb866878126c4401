"""The PyBullet plant of the walking robot, and the runner that joins it to the walking loop.

Modules, one concept each:

- ``world``: the PyBullet world of a scene (floor with pits, bars, boxes, ball, robot)
- ``sensors``: what the robot's sensors tell (pose, joints, soles, ZMP, falls) as an Observation
- ``plant``: world + sensors + joint motors: observations out, joint commands in
- ``runner``: :class:`Simulation`, the walking loop (:mod:`stepopt.loop`) joined to the plant
"""
