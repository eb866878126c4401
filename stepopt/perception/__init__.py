"""Perception with the robot's own stereo cameras (paper, section II-A).

Modules, one concept each:

- ``camera_model``: pinhole camera and rectified stereo rig (OpenCV pixel convention)
- ``images``: a stereo frame (two RGB images and their time stamp)
- ``tracking``: CAMShift on a hue-saturation back-projection, with a lost/re-acquire rule
- ``stereo``: SGBM disparity and the 3-D points of an image region, in the camera frame
- ``outliers``: statistical outlier removal (k nearest neighbours)
- ``estimates``: ball centre and bar axis from their points, with uncertainty and status
- ``camera_pose``: the camera's world pose from the measured joints (Pinocchio FK) and the extrinsic
- ``pipeline``: :class:`Perception`, a stereo frame and a camera pose in, estimates out
- ``change_filter``: which estimates are worth a replan (threshold from the uncertainty, rate limit)
- ``chessboard``: the calibration board, its corners and its pose (PnP)
- ``handeye``: Tsai–Lenz hand-eye calibration with its checks and residuals
- ``extrinsic``: the calibrated camera mount, saved and loaded as JSON

Nothing here talks to PyBullet: the simulated cameras are in :mod:`stepopt.sim.cameras`.
"""
