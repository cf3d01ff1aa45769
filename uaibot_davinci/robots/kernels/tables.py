"""The packed tables' slots and views (see ``robots.packing``): a kernel entry takes a few
buffers and a layout, and takes its arrays back out by slot number.

``v1`` .. ``v4``: the view of slot s (1 to 4 dimensions) of a buffer, from the layout's row s
(offset, then the shape). They are called, not inlined by numba: a kernel entry takes
some thirty views once per call, and inlined, each was compiled again in every entry (10 %
of a first thesis step's compile time); called, the step's kernels measured no slower. Slot numbers are positions in the tuples below, which the Python
side packs in the same order.

- :data:`ENGINE_CONST`: a distance engine's fixed tables and scratch (float64, int64, bool
  arrays: one buffer each), :data:`ENGINE_STATE`: what the engine changes between calls and
  a cart shares (its own buffers, or a cart's with a layout of the engine's block);
- :data:`CART`: a cart's tables, state and outputs (float64, int64, int32, bool).
"""

from __future__ import annotations

from ..._numba import njit

__all__ = ["ENGINE_CONST", "ENGINE_STATE", "CART", "v1", "v2", "v3", "v4", "slot"]

#: A distance engine's fixed tables (the candidates, bodies and groups, the arm's primitives
#: and DH tables, the other arms' frames) and its scratch and outputs.
ENGINE_CONST = (
    # float64
    "mu2", "grp_mu2", "body_lo", "body_hi", "arm_local", "F_others", "theta", "d",
    "cos_alpha", "sin_alpha", "a", "base", "mins", "arm_radius", "no_check",
    # int64
    "cand_a", "cand_b", "fam", "self_link", "other", "other_link", "labels", "body",
    "grp_start", "grp_a", "grp_b", "arm_link", "counts", "row_of",
    # bool
    "revolute", "rev_others", "rows_off")

#: What an engine changes between calls, in ``robots.engine_tables.STATE_FIELDS``' order.
ENGINE_STATE = ("kind", "half", "rot", "pos", "lo", "hi", "pool_v", "pool_w", "pool_acc",
                "pool_reach", "pool_radius", "warm_last", "warm_next", "warm_ran", "fam_rows",
                "fam_gain", "fam_dsafe", "fam_vrec")

#: A cart's tables (``robots.cart_rows``), its pool and warm starts (the engines' state,
#: engine after engine), the configurations and the outputs the kernels write.
CART = (
    # float64
    "theta", "d", "cos_alpha", "sin_alpha", "a", "base", "local", "q", "half", "rot", "pos",
    "lo", "hi", "body_lo", "body_hi", "grp_mu2", "mu2", "warm_last", "warm_next", "fam_gain",
    "fam_dsafe", "fam_vrec", "mins", "worst", "radius", "pool_v", "pool_w", "pool_acc",
    "pool_reach", "pool_radius", "sweep_worst",
    # int64
    "n", "link", "m", "pool_start", "copy_dst", "copy_src", "copy_len", "grp_range",
    "cand_start", "kind", "counts", "measured", "rows", "short", "sweep_short", "row_of",
    "grp_start", "grp_a", "grp_b", "cand_a", "cand_b", "self_link", "other_arm", "other_prim",
    "body", "fam", "other_link", "labels",
    # int32: none (the buffer is there for the kernels' argument list)
    # bool
    "rev", "warm_ran", "fam_rows")


def slot(table: tuple, name: str) -> int:
    """The slot number of ``name`` in ``table`` (ENGINE_CONST, ENGINE_STATE or CART)."""
    return table.index(name)


@njit(internal=True)
def v1(buf, lay, s):
    """Slot s of ``buf`` as a 1-D view."""
    o = lay[s, 0]
    return buf[o:o + lay[s, 1]]


@njit(internal=True)
def v2(buf, lay, s):
    """Slot s of ``buf`` as a 2-D view."""
    o = lay[s, 0]
    n0, n1 = lay[s, 1], lay[s, 2]
    return buf[o:o + n0 * n1].reshape((n0, n1))


@njit(internal=True)
def v3(buf, lay, s):
    """Slot s of ``buf`` as a 3-D view."""
    o = lay[s, 0]
    n0, n1, n2 = lay[s, 1], lay[s, 2], lay[s, 3]
    return buf[o:o + n0 * n1 * n2].reshape((n0, n1, n2))


@njit(internal=True)
def v4(buf, lay, s):
    """Slot s of ``buf`` as a 4-D view."""
    o = lay[s, 0]
    n0, n1, n2, n3 = lay[s, 1], lay[s, 2], lay[s, 3], lay[s, 4]
    return buf[o:o + n0 * n1 * n2 * n3].reshape((n0, n1, n2, n3))
