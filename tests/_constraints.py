"""Constraint families the control tests share."""

import numpy as np

import uaibot_davinci as ud


class Hold(ud.Constraint):
    """qdot = 0 on every joint (equalities): the arm cannot move, so a step that must move it
    (a pair inside an obstacle, a task far away) is infeasible or still."""

    name = "hold"

    def rows(self, state):
        n = state.arm.n
        return ud.Rows(np.eye(n), np.zeros(n), equality=True)
