"""The thesis's keyword form of a controller, as a factory of tasks and constraint families.

``QPController(arm, target=T, obstacles=walls, chest=chest, d_safe=0.01, eta=0.5, ...)`` is
the thesis's controller (Table 1 gains by default): :func:`thesis_setup` turns those keywords
into what the composed form takes, ``QPController(arm, tasks=[...], constraints=[...])``:
the tasks (a :class:`~.tasks.PoseTask` to ``target``), the constraint families (collision
rows for the walls, the chest, the arm itself and the other arms; joint and speed limits,
the parallelogram couplings, the setup lock) and the pair families the controller's distance
engine measures (every one, even those without rows, so that a run without collision rows
still reports how close it came: the thesis's comparison run).

Given ``constraints=[...]``, those are the rows and no others; the keyword families are still
measured (reported in results) unless a constraint's family takes their name, and
``extra_constraints`` add to them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from ..collision.options import DEFAULT_MAX_ITER, DEFAULT_TOL
from ..interop import accept_uaibot
from ..robots.distance_rows import PairFamily, SelfPairs, StaticObstacles, other_arm_families
from ..robots.manipulator import Manipulator, RigidBody
from ..validation import as_gain
from .constraints import (CollisionRows, Constraint, CouplingRows, JointLimitRows,
                          SetupLockRows, VelocityLimits)
from .tasks import PoseTask, Task

__all__ = ["ControllerSetup", "THESIS_KEYWORDS", "thesis_setup"]

#: The keywords of the thesis's form and their defaults (thesis Table 1; see
#: :class:`~.controller.QPController` for what each means).
THESIS_KEYWORDS: dict[str, Any] = {
    "target": None, "task": None, "obstacles": (), "chest": None, "other_arms": (),
    "q_others": None, "eta": 0.5, "eta_auto": 0.5, "d_safe": 0.01, "mu": 0.5,
    "mu_auto": 0.25, "xi": 1.0, "sigma": 0.2, "external": True, "chest_rows": True,
    "self_collision": True, "arm_rows": True, "joint_limits": True, "coupling": True,
    "lock_setup": False, "extra_constraints": (), "tol": DEFAULT_TOL,
    "max_iter": DEFAULT_MAX_ITER, "velocity_limits": True, "arm_pairs_excluded": None,
}

_SWITCHES = ("external", "chest_rows", "self_collision", "arm_rows", "joint_limits",
             "coupling", "lock_setup")


@dataclass
class ControllerSetup:
    """What a controller is made of (see the module).

    Attributes:
        tasks: the tasks, summed into the objective. constraints: the row families.
        families: the pair families the distance engine measures, in order.
        mu_names: ``id(family) -> the keyword that set its mu`` (errors name it).
        q_others: where the other arms are held (None: their q0). d_safe: m, reported in
            results. tol, max_iter: the distances' stopping rule.
    """

    tasks: list[Task]
    constraints: list[Constraint]
    families: list[PairFamily]
    mu_names: dict[int, str] = field(default_factory=dict)
    q_others: Sequence[Any] | None = None
    d_safe: float = 0.01
    tol: float = DEFAULT_TOL
    max_iter: int = DEFAULT_MAX_ITER


def _tasks(tasks: Any, task: Any, target: Any) -> list[Task]:
    """The task list from ``tasks=``, or ``task=``, or ``target=`` (a pose task)."""
    if tasks is not None:
        if isinstance(tasks, np.ndarray) or callable(tasks):
            raise TypeError("tasks must be a Task or a list of Tasks; give a pose (4, 4) or a "
                            "moving target as target=...")
        if task is not None or target is not None:
            raise TypeError("give either tasks=[...] or target / task, not both")
        if isinstance(tasks, Task):
            tasks = [tasks]
        tasks = list(tasks)
        if not tasks:
            raise ValueError("tasks must hold at least one Task")
    else:
        if task is None:
            if target is None:
                raise ValueError("give a target (4, 4) pose, a task or tasks")
            task = PoseTask(target)
        tasks = [task]
    for i, tk in enumerate(tasks):
        if not isinstance(tk, Task):
            raise TypeError(f"tasks[{i}] must be a Task, got {type(tk).__name__}")
    return tasks


def _checked_constraints(values: Any, what: str) -> list[Constraint]:
    if isinstance(values, Constraint):
        values = [values]                       # one family, as tasks= takes one task
    elif isinstance(values, (str, bytes)) or not hasattr(values, "__iter__"):
        raise TypeError(f"{what} must be a Constraint or a sequence of them, "
                        f"got {type(values).__name__}")
    out = list(values)
    for i, c in enumerate(out):
        if not isinstance(c, Constraint):
            raise TypeError(f"{what}[{i}] must be a Constraint, got {type(c).__name__}")
    return out


def thesis_setup(arm: Manipulator, tasks: Sequence[Task] | None = None,
                 constraints: Sequence[Constraint] | None = None,
                 **keywords: Any) -> ControllerSetup:
    """The tasks, constraint families and measured pair families of the thesis's keyword form
    (see the module; the keywords and defaults: :data:`THESIS_KEYWORDS`).

    Raises:
        TypeError: naming an unknown keyword, or a keyword of the wrong type.
        ValueError: naming a keyword with a bad value.
    """
    for name in keywords:
        if name not in THESIS_KEYWORDS:
            raise TypeError(f"QPController() got an unexpected keyword argument {name!r}; "
                            f"the keywords are arm, tasks, constraints, solver, K, damping, "
                            f"guarantee, guarantee_passes, soft_weight, solver_options and "
                            f"{', '.join(THESIS_KEYWORDS)}")
    kw = {**THESIS_KEYWORDS, **keywords}
    task_list = _tasks(tasks, kw["task"], kw["target"])
    eta, eta_auto = as_gain(kw["eta"], "eta"), as_gain(kw["eta_auto"], "eta_auto")
    d_safe = as_gain(kw["d_safe"], "d_safe", allow_zero=True)
    mu = as_gain(kw["mu"], "mu", allow_inf=True)
    mu_auto = as_gain(kw["mu_auto"], "mu_auto", allow_inf=True)
    for flag in _SWITCHES:
        if not isinstance(kw[flag], (bool, np.bool_)):     # "no" would switch it on
            raise TypeError(f"{flag} must be True or False, got {kw[flag]!r}")
    ext = StaticObstacles(accept_uaibot(kw["obstacles"], "obstacles"), mu, name="external")
    fams: list[PairFamily] = [ext] if len(ext.primitives) else []
    chest = accept_uaibot(kw["chest"], "chest")
    chest_fam = None
    if chest is not None:
        if not isinstance(chest, RigidBody):
            raise TypeError(f"chest must be a RigidBody (e.g. davinci.chest), got "
                            f"{type(chest).__name__}")
        chest_fam = StaticObstacles(chest, mu, exclude=arm.chest_excluded, name="chest")
        fams.append(chest_fam)
    self_fam = SelfPairs(mu_auto)
    fams.append(self_fam)
    arm_fams = other_arm_families(arm, list(kw["other_arms"]), mu_auto, kw["arm_pairs_excluded"])
    fams += arm_fams
    if constraints is not None:
        rows = _checked_constraints(constraints, "constraints")
        own: list[PairFamily] = []
        for c in rows:
            if isinstance(c, CollisionRows) and isinstance(c.family, PairFamily) \
                    and all(c.family is not f for f in own):
                own.append(c.family)
        taken = {f.name for f in own}
        fams = [f for f in fams if f.name not in taken] + own
    else:
        rows = _keyword_rows(arm, kw, ext, chest_fam, self_fam, arm_fams, eta, eta_auto, d_safe)
    rows.extend(_checked_constraints(kw["extra_constraints"], "extra_constraints"))
    mu_names = {id(f): "mu_auto" for f in [self_fam] + arm_fams}
    mu_names.update({id(f): "mu" for f in (ext, chest_fam) if f is not None})
    return ControllerSetup(task_list, rows, fams, mu_names, kw["q_others"], d_safe,
                           kw["tol"], kw["max_iter"])


def _keyword_rows(arm: Manipulator, kw: dict, ext: StaticObstacles, chest_fam: StaticObstacles | None,
                  self_fam: SelfPairs, arm_fams: list, eta: float, eta_auto: float,
                  d_safe: float) -> list[Constraint]:
    """The row families the keywords switch on, in the thesis's order."""
    rows: list[Constraint] = []
    if kw["external"] and len(ext.primitives):
        rows.append(CollisionRows(ext, eta, d_safe))
    if kw["chest_rows"] and chest_fam is not None:
        rows.append(CollisionRows(chest_fam, eta, d_safe))
    if kw["self_collision"]:
        rows.append(CollisionRows(self_fam, eta_auto, d_safe))
    if kw["arm_rows"]:
        rows += [CollisionRows(f, eta_auto, d_safe) for f in arm_fams]
    if kw["joint_limits"]:
        rows.append(JointLimitRows(kw["xi"]))
    v = kw["velocity_limits"]
    if v is not False and v is not None:
        rows.append(VelocityLimits(None if v is True else v))
        rows[-1].speeds(arm)                       # checks the shape now
    if kw["coupling"]:
        rows.append(CouplingRows(kw["sigma"]))
    if kw["lock_setup"]:
        rows.append(SetupLockRows())
    return rows
