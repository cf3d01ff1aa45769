"""uaibot_davinci: the da Vinci Si surgical robot for UAIBot users.

Kinematics (DH chains, batched forward kinematics and Jacobians), the da Vinci Si model as
data, collision primitives and distances, and a collision-avoiding QP velocity controller.
Everything is a float64 ``numpy.ndarray`` in SI units; poses are 4x4 homogeneous transforms.
"""

from .collision.primitives import Ball, Box, Cylinder, PrimitiveArrays, pack
from .robots import (Coupling, DaVinci, DHChain, LinkGeometry, Manipulator, MeshRef, RigidBody,
                     create_davinci, load_model_data)
from .spatial import S, axis_angle_error, inv_htm, rotx, roty, rotz, trn
from .validation import as_htm, is_htm

__version__ = "0.1.0"

__all__ = [
    "__version__",
    # spatial maths
    "trn", "rotx", "roty", "rotz", "inv_htm", "S", "axis_angle_error", "is_htm", "as_htm",
    # robots
    "DHChain", "Manipulator", "RigidBody", "LinkGeometry", "MeshRef", "Coupling", "DaVinci",
    "create_davinci", "load_model_data",
    # collision
    "Box", "Cylinder", "Ball", "PrimitiveArrays", "pack",
]
