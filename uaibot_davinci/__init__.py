"""uaibot_davinci: the da Vinci Si surgical robot for UAIBot users.

Kinematics (DH chains, batched forward kinematics and Jacobians), the da Vinci Si model as
data, collision primitives and distances (alternating projections with AABB pruning), a
collision-avoiding QP velocity controller, and offline HTML animations and plotly figures.
Everything is a float64 ``numpy.ndarray`` in SI units; poses are 4x4 homogeneous transforms.

Data path: model data (JSON) -> DH chain (frames, point Jacobians) -> world primitives ->
AABB broad phase -> batched alternating projections -> distance rows (d, J) -> constraint
families + task objective -> qpsolvers -> qdot -> trajectory -> HTML and figures.
"""

from . import analysis, scenes
from .collision import (Ball, Box, Cylinder, DistanceResult, MovingObstacle, PairDistances,
                        Primitive,
                        PrimitiveArrays, aabb, distance_pairs, pack, project)
from .collision import Capsule
from .collision.distance import distance
from .control import (CollisionRows, Constraint, CouplingRows, DistanceConstraint,
                      JointLimitRows, MultiArmController, MultiRunResult, MultiStepResult, NoTask,
                      PoseTask, PositionTask, PostureTask, QPController, QPProblem, Rows,
                      RunResult, SetupLockRows, StepResult, StepState, Task, VelocityLimits,
                      build_qp, default_solver, thesis_setup)
from .control.escape import EscapeSettings, TrackingTask
from .control.port import PortConstraint, PortTipTask
from .control.tasks import AxisAnglePoseTask, rotation_vector
from .control.results import EscapeRecord
from .planning import (GoalSet, JointSpace, PathChecker, PathReference, PlanResult,
                       goal_configurations, plan)
from .render import Frame, Simulation, result_figures, save_figures
from .robots import (Coupling, DaVinci, DHChain, Instrument, LinkGeometry, Manipulator, MeshRef,
                     RigidBody, create_davinci, load_model_data)
from .robots.distance_rows import (ArmDistances, DistanceEngine, DistanceRows, OtherArm,
                                    PairFamily, SelfPairs, StaticObstacles, StepDistances)
from .spatial import S, axis_angle_error, inv_htm, rotx, roty, rotz, trn
from .validation import as_htm, is_htm

__version__ = "0.1.0"

__all__ = [
    "__version__",
    # spatial maths
    "trn", "rotx", "roty", "rotz", "inv_htm", "S", "axis_angle_error", "is_htm", "as_htm",
    # robots
    "DHChain", "Manipulator", "RigidBody", "LinkGeometry", "MeshRef", "Coupling", "Instrument", "DaVinci",
    "create_davinci", "load_model_data",
    # collision
    "Box", "Cylinder", "Ball", "Capsule", "MovingObstacle", "Primitive", "PrimitiveArrays", "pack", "project", "aabb",
    "distance", "distance_pairs", "DistanceResult", "PairDistances", "ArmDistances",
    "DistanceRows", "DistanceEngine", "StepDistances", "PairFamily", "StaticObstacles",
    "SelfPairs", "OtherArm",
    # control
    "QPController", "MultiArmController", "MultiRunResult", "MultiStepResult", "NoTask", "VelocityLimits",
    "RunResult", "StepResult", "Task", "PoseTask", "PositionTask", "Constraint",
    "Rows", "CollisionRows", "JointLimitRows", "CouplingRows", "SetupLockRows", "default_solver",
    "StepState", "QPProblem", "PostureTask", "DistanceConstraint", "build_qp", "thesis_setup",
    # the instrument at its port (issue 22)
    "PortConstraint", "PortTipTask", "AxisAnglePoseTask", "rotation_vector",
    # planning (issue 21)
    "PathChecker", "JointSpace", "GoalSet", "goal_configurations", "PlanResult", "plan",
    "PathReference", "EscapeRecord", "EscapeSettings", "TrackingTask",
    # scenes and rendering
    "scenes", "analysis", "Simulation", "Frame", "result_figures", "save_figures",
]
