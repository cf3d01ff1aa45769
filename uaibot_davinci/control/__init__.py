"""Control: tasks, constraint families, the QP of each step and the simulation loop."""

from .constraints import (CollisionRows, Constraint, CouplingRows, JointLimitRows, Rows,
                          SetupLockRows, StepState)
from .controller import QPController, QPProblem, RunResult, StepResult
from .qp import QPSolution, default_solver, objective, solve_qp
from .tasks import PoseTask, PositionTask, Task

__all__ = ["Task", "PoseTask", "PositionTask", "Constraint", "Rows", "StepState", "CollisionRows",
           "JointLimitRows", "CouplingRows", "SetupLockRows", "QPController", "QPProblem", "StepResult",
           "RunResult", "QPSolution", "objective", "solve_qp", "default_solver"]
