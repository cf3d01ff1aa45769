"""Robots: a general DH chain, arms that carry collision primitives, and the da Vinci Si model."""

from .chain import PRISMATIC, REVOLUTE, DHChain
from .davinci import DaVinci, create_davinci, load_model_data
from .body import RigidBody
from .manipulator import Coupling, LinkGeometry, Manipulator
from .instrument import Instrument
from .mesh import MeshRef

__all__ = ["DHChain", "REVOLUTE", "PRISMATIC", "Manipulator", "RigidBody", "LinkGeometry",
           "MeshRef", "Coupling", "Instrument", "DaVinci", "create_davinci", "load_model_data"]
