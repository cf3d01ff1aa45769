"""Type codes of the packed primitive form (no imports: kernels and user classes share them).

A row of :class:`~uaibot_davinci.collision.primitives.PrimitiveArrays` carries one of these
codes; the compiled kernels in ``kernels.py`` dispatch on it.
"""

#: Type codes of the packed form.
BOX, CYLINDER, BALL = 0, 1, 2
#: Number of primitive types (valid codes are 0 .. N_TYPES - 1).
N_TYPES = 3
#: Names of the types, indexed by code (for messages).
TYPE_NAMES = ("Box", "Cylinder", "Ball")
