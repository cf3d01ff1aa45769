"""Motion planning for one arm among its obstacles: the way out of a local minimum.

- :class:`PathChecker`: certified state and edge checks (the controller's step check);
- :func:`goal_configurations`: inverse kinematics of a target pose from several seeds,
  each configuration validated;
- :func:`plan`: bidirectional RRT-Connect with shortcutting, every edge certified;
- :class:`PathReference`: the path as a moving reference q_ref(t) within the speed limits.
"""

from .checker import PathChecker
from .goals import GoalSet, goal_configurations
from .reference import PathReference
from .rrt import PlanResult, plan
from .space import JointSpace

__all__ = ["PathChecker", "JointSpace", "GoalSet", "goal_configurations", "PlanResult", "plan",
           "PathReference"]
