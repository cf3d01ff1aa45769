"""Control: tasks, constraint families, the QP of each step and the simulation loop.

- ``tasks``: what the objective drives to zero (PoseTask, PositionTask, PostureTask, NoTask);
- ``constraints``: the row families (collision, joint and speed limits, couplings, setup
  lock, a user's DistanceConstraint) and the step state they read; ``port``: PortConstraint
  (the instrument shaft kept at its port);
- ``controller``: QPController (one arm), composed from tasks and constraints; ``thesis``:
  the thesis's keyword form as a factory of them; ``multi``: MultiArmController (a cart);
- ``workspace`` (the solver arrays, the per-arm block), ``dispatch`` (which families the
  compiled path writes), ``soften`` (infeasible steps), ``guarantee`` (the step checked
  against the true distances), ``loop`` (one run loop), ``results``;
- ``reference``: ``build_qp``, the step's QP written plainly (the compiled path's reference).
"""

from .constraints import (CollisionRows, Constraint, CouplingRows, DistanceConstraint,
                          JointLimitRows, Rows, SetupLockRows, StepState, VelocityLimits)
from .controller import QPController
from .multi import MultiArmController
from .port import PortConstraint
from .qp import QPSolution, default_solver, objective, solve_qp
from .reference import build_qp
from .results import MultiRunResult, MultiStepResult, QPProblem, RunResult, StepResult
from .tasks import NoTask, PoseTask, PositionTask, PostureTask, Task
from .thesis import THESIS_KEYWORDS, ControllerSetup, thesis_setup
from .workspace import ArmBlock, QPWorkspace

__all__ = ["Task", "PoseTask", "PositionTask", "PostureTask", "Constraint", "Rows", "StepState",
           "CollisionRows", "DistanceConstraint", "JointLimitRows", "VelocityLimits",
           "CouplingRows", "SetupLockRows", "PortConstraint", "QPController", "QPProblem", "StepResult",
           "RunResult", "MultiArmController", "MultiRunResult", "MultiStepResult", "NoTask",
           "QPSolution", "objective", "solve_qp", "default_solver", "build_qp", "thesis_setup",
           "THESIS_KEYWORDS", "ControllerSetup", "ArmBlock", "QPWorkspace"]
