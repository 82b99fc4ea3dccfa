"""coex-ctrl: whole-body task-priority control of the Co-Ex bipedal exoskeleton.

The controller never imports the simulator: it reads the robot from MJCF, takes a
:class:`~coex_ctrl.interface.State` every tick and returns joint torques. Conventions
throughout: SI units; ``q`` in MuJoCo's qpos layout (base quaternion w x y z); ``v`` in
Pinocchio's free-flyer convention (base linear and angular velocity in the base frame,
then joint rates); Jacobians and wrenches ``[linear; angular]``, world-aligned, at the
API; Featherstone's ``[angular; linear]`` only inside the recursions.

Package map:

* :mod:`coex_ctrl.interface`: what a controller receives (State, FootSensor) and returns
  (Command).
* :mod:`coex_ctrl.model`: the rigid-body model, read once from an MJCF file.
* :mod:`coex_ctrl.models`: the model files shipped as package data (``EXO_XML`` ...).
* :mod:`coex_ctrl.wearer`: the wearer's de Leva segments coupled to the exo links.
* :mod:`coex_ctrl.spatial`: spatial (6D) vector algebra in Featherstone's notation.
* :mod:`coex_ctrl.kinematics`: frame poses, Jacobians, ``J̇ v`` and the CoM (Table I).
* :mod:`coex_ctrl.dynamics`: NE and MNE (Tables III and IV), M, C, G and ``A_G``.
* :mod:`coex_ctrl.contacts`: flat-foot contacts, friction pyramids and force ramps.
* :mod:`coex_ctrl.hqp`: the strict hierarchical QP and its back-ends.
* :mod:`coex_ctrl.tasks`: the tasks' rows (frame pose, CoM, momentum rate, posture, forces).
* :mod:`coex_ctrl.wbc`: the whole-body QP: physics at level 0, the tasks below, torques.
* :mod:`coex_ctrl.gains`: the stack's gains, shared by the balance and walking controllers.
* :mod:`coex_ctrl.controller`: the balance controller (standing, double support).
* :mod:`coex_ctrl.walking`: the walking controller (``phases``: the phase machine,
  ``references``: ZMP, CoM, CoM height and step adjustment, ``stack``: from phase and
  references to levels, ``controller``: the tick).
* :mod:`coex_ctrl.gait`: footsteps, ZMP reference, CoM preview, CoM height, swing paths.
* :mod:`coex_ctrl.feedback`: the locomotion feedback: ZIF, BAC and CMC.
* :mod:`coex_ctrl.joint_pd`: a baseline joint PD with gravity compensation.
"""

from coex_ctrl.model import RobotModel

__all__ = ["RobotModel"]
__version__ = "0.1.0"
