"""Tasks of the stack, one concept per module.

- ``frame``: :class:`FrameTask` (6D pose), :class:`PositionTask`, :class:`OrientationTask`
- ``com``: :class:`ComTask` (3D or ground projection)
- ``gaze``: :class:`GazeTask` (camera optical axis toward a point)
- ``posture``: :class:`PostureTask` (joints toward a reference)
"""

from stepopt.control.tasks.com import ComTask
from stepopt.control.tasks.frame import FrameTask, OrientationTask, PositionTask
from stepopt.control.tasks.gaze import GazeTask
from stepopt.control.tasks.posture import PostureTask

__all__ = ["ComTask", "FrameTask", "GazeTask", "OrientationTask", "PositionTask", "PostureTask"]
