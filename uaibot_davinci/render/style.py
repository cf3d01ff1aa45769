"""The page's colours: one hue per recorded arm, greys for what only stands there, and the
two colours that carry meaning (amber: closer than d_safe; red: in penetration)."""

from __future__ import annotations

import numpy as np

__all__ = ["ARM_COLORS", "IDLE_COLORS", "CHEST_COLOR", "OBSTACLE_COLOR", "OBSTACLE_OPACITY",
           "MESH_COLOR", "AMBER", "RED", "ESCAPE_COLOR", "RCM_COLOR", "SHAFT_COLOR", "blend"]

#: arms that were recorded (controlled), one hue each (dark, light for alternate links); none
#: is red or amber, which mean "penetration" and "closer than d_safe"
ARM_COLORS = (("#1f5fc4", "#5b8fe0"), ("#0b8a7e", "#45b8ad"), ("#6a47bd", "#9f86e0"),
              ("#8a5a2b", "#b9875a"))
IDLE_COLORS = ("#a9b0ba", "#c8cdd4")   #: arms that only stand there
CHEST_COLOR = "#858b95"
#: obstacles: a cool slate, translucent, with dark opaque outlines (the page draws them), so
#: that a plate with holes reads as one (the holes' edges show) and not as a table top
OBSTACLE_COLOR = "#6f8796"
OBSTACLE_OPACITY = 0.38
MESH_COLOR = "#d9dde3"
AMBER = "#ffb000"   #: pairs closer than d_safe
RED = "#e0101a"     #: pairs in penetration (signed distance < 0)
#: a run's escapes from local minima: the planned tool-tip paths, their waypoints and their
#: marks on the time slider (and the planned paths on a C-space map): a cyan no arm, axis,
#: amber or red uses
ESCAPE_COLOR = "#00a3cc"
RCM_COLOR = "#ffffff"     #: each arm's remote centre of motion (``show_rcm``): a white ball
SHAFT_COLOR = "#101418"   #: the instrument shaft line (``show_rcm``), through the white ball


def blend(a: str, b: str, w: float) -> str:
    """``#rrggbb`` between colours ``a`` and ``b`` (both ``#rrggbb``), ``w`` of the way to b."""
    ca = np.array([int(a[i:i + 2], 16) for i in (1, 3, 5)], dtype=float)
    cb = np.array([int(b[i:i + 2], 16) for i in (1, 3, 5)], dtype=float)
    c = np.round((1 - w) * ca + w * cb).astype(int)
    return "#" + "".join(f"{v:02x}" for v in c)
