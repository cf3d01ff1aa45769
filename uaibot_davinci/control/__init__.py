"""Control: tasks, constraint families, the QP of each step and the simulation loop."""

from .constraints import (CollisionRows, Constraint, CouplingRows, JointLimitRows, Rows,
                          SetupLockRows, StepState, VelocityLimits)
from .controller import QPController, QPProblem, RunResult, StepResult
from .multi import MultiArmController, MultiRunResult, MultiStepResult
from .qp import QPSolution, default_solver, objective, solve_qp
from .tasks import NoTask, PoseTask, PositionTask, Task

__all__ = ["Task", "PoseTask", "PositionTask", "Constraint", "Rows", "StepState", "CollisionRows",
           "JointLimitRows", "VelocityLimits", "CouplingRows", "SetupLockRows", "QPController",
           "QPProblem", "StepResult", "RunResult", "MultiArmController", "MultiRunResult",
           "MultiStepResult", "NoTask", "QPSolution", "objective", "solve_qp", "default_solver"]
