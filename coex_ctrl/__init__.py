"""coex-ctrl: whole-body task-priority control of the Co-Ex bipedal exoskeleton.

Modules: :mod:`coex_ctrl.model` (the rigid-body model read from MJCF),
:mod:`coex_ctrl.spatial` (spatial algebra), :mod:`coex_ctrl.kinematics` (Table I),
:mod:`coex_ctrl.dynamics` (Tables III and IV, the mass and centroidal matrices).
"""

from coex_ctrl.model import RobotModel

__all__ = ["RobotModel"]
__version__ = "0.1.0"
