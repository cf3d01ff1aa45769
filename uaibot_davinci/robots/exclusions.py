"""Pairs of primitives left without collision rows: reading and checking the exclusion lists.

A pair may be excluded only *by construction*: its distance cannot change whatever the
configuration (the same rigid body, a relative pose fixed by the model, or a motion the
distance does not see, such as a cylinder turning about its own axis), or it is a shared part
that touches or overlaps by design and can never come closer than that (the columns of two
neighbouring arms, which only slide past each other along parallel vertical axes). Anything
else gets a row. ``tests/robots/test_exclusions.py`` checks every exclusion of the model data
against random configurations over the whole joint range; ``docs/method.md`` lists them.

Two kinds of lists:

- **static** (an arm against fixed primitives: ``arm.chest_excluded``, ``StaticObstacles``'
  ``exclude``): ``(link, primitive or None, obstacle or None)``, the arm's link, the index of
  the primitive within the link (None: all of the link's) and the index of the obstacle
  primitive (None: every one). The older two-entry form ``(link, primitive or None)`` means
  every obstacle.
- **self pairs** (``SelfPairs``' ``excluded``, an arm's ``self_excluded_pairs`` and
  ``self_excluded_primitives``): ``(link, link)`` (every primitive pair of the two links) or
  ``(link, primitive or None, link, primitive or None)``: one primitive pair of the two links
  (the pair a pivot pins together), the others keeping their rows.
- **arm pairs** (``arm_pairs_excluded``, ``OtherArm``'s ``exclude``): either
  ``(link, primitive or None, other link, other primitive or None)``, for every pair of arms
  it is given to (the first two entries on the arm whose engine measures the pair), or
  ``(arm, link, primitive or None, other arm, other link, other primitive or None)`` with the
  two arms' indices in their cart (``DaVinci.arms``): it applies only to that pair of arms of
  that cart (either way round), which is how the model data name the columns that touch.
"""

from __future__ import annotations

from typing import Any, Iterable

import numpy as np

__all__ = ["static_exclusions", "check_static_ranges", "self_pair_entries",
           "self_pair_exclusions", "arm_pair_entries", "pair_exclusions", "cart_of"]


def _index(v: Any, name: str, none_ok: bool) -> int | None:
    """One entry of an exclusion: an int >= 0 (or None where allowed)."""
    if v is None and none_ok:
        return None
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
        raise TypeError(f"{name} must be an integer{' or None' if none_ok else ''}, got {v!r}")
    if v < 0:
        raise ValueError(f"{name} must be >= 0, got {v!r}")
    return int(v)


def _entries(value: Any, name: str) -> list:
    """The entries of an exclusion list (a sequence of tuples/lists), as a list."""
    if isinstance(value, (str, bytes, dict)) or not isinstance(value, Iterable):
        raise TypeError(f"{name} must be a sequence of tuples (see robots.exclusions), got "
                        f"{type(value).__name__}: {value!r}")
    out = list(value)
    for i, e in enumerate(out):
        if isinstance(e, (str, bytes)) or not isinstance(e, (tuple, list, np.ndarray)):
            raise TypeError(f"{name}[{i}] must be a tuple of indices, got {e!r}")
    return out


def static_exclusions(value: Any, name: str = "exclude") -> tuple[tuple, ...]:
    """``value`` as ``(link, primitive or None, obstacle or None)`` triples (a pair
    ``(link, primitive or None)`` means every obstacle). TypeError / ValueError naming
    ``name`` for anything else; ranges are checked against an arm by
    :func:`check_static_ranges`."""
    out = []
    for i, e in enumerate(_entries(value, name)):
        if len(e) not in (2, 3):
            raise ValueError(f"{name}[{i}] must be (link, primitive or None[, obstacle or "
                             f"None]), got {tuple(e)!r}")
        link = _index(e[0], f"{name}[{i}] link", False)
        prim = _index(e[1], f"{name}[{i}] primitive", True)
        obst = _index(e[2], f"{name}[{i}] obstacle", True) if len(e) == 3 else None
        out.append((link, prim, obst))
    return tuple(out)


def _check_link(arm: Any, link: int, prim: int | None, what: str) -> None:
    """ValueError when ``link`` (and ``prim`` within it) is not one of ``arm``'s."""
    if link >= arm.n:
        raise ValueError(f"{what}: link {link} is not a link of {arm.name!r} (links 0.."
                         f"{arm.n - 1})")
    if prim is not None:
        count = int(np.count_nonzero(np.asarray(arm.primitive_link) == link))
        if prim >= count:
            raise ValueError(f"{what}: link {link} of {arm.name!r} has {count} primitives "
                             f"(0..{count - 1}), got primitive {prim}")


def check_static_ranges(entries: tuple, arm: Any, n_obstacles: int, name: str = "exclude"
                        ) -> None:
    """ValueError naming ``name`` when an entry of :func:`static_exclusions` names a link or
    primitive ``arm`` does not have, or an obstacle index >= ``n_obstacles``."""
    for i, (link, prim, obst) in enumerate(entries):
        what = f"{name}[{i}] = {(link, prim, obst)!r}"
        _check_link(arm, link, prim, what)
        if obst is not None and obst >= n_obstacles:
            raise ValueError(f"{what}: obstacle {obst} is out of range ({n_obstacles} "
                             f"obstacle primitives)")


def self_pair_entries(value: Any, name: str = "excluded") -> tuple[tuple, ...]:
    """``value`` as self-pair entries: ``(link, link)`` pairs or ``(link, primitive or None,
    link, primitive or None)`` 4-tuples, each kept in its form, of ints >= 0. TypeError when
    ``value`` is not a sequence, ValueError naming ``name`` and the entry otherwise; ranges
    are checked against an arm by :func:`self_pair_exclusions`."""
    if isinstance(value, (str, bytes, dict)) or not isinstance(value, Iterable):
        raise TypeError(f"{name} must be a sequence of (link, link) or (link, primitive, link, "
                        f"primitive) entries, got {type(value).__name__}: {value!r}")
    out = []
    for i, e in enumerate(value):
        ok = (not isinstance(e, (str, bytes)) and isinstance(e, (tuple, list, np.ndarray))
              and len(e) in (2, 4))
        if ok:
            links = (e[0], e[1]) if len(e) == 2 else (e[0], e[2])
            prims = () if len(e) == 2 else (e[1], e[3])
            ok = all(not isinstance(v, (bool, np.bool_)) and isinstance(v, (int, np.integer))
                     and v >= 0 for v in links)
            ok = ok and all(v is None or (not isinstance(v, (bool, np.bool_))
                                          and isinstance(v, (int, np.integer)) and v >= 0)
                            for v in prims)
        if not ok:
            raise ValueError(f"{name} must hold (link, link) pairs of ints >= 0 or (link, "
                             f"primitive, link, primitive) entries (a primitive may be None), "
                             f"got {name}[{i}] = {e!r}")
        out.append(tuple(None if v is None else int(v) for v in e))
    return tuple(out)


def self_pair_exclusions(entries: Iterable[tuple], arm: Any, name: str = "excluded"
                         ) -> tuple[tuple, ...]:
    """Entries of :func:`self_pair_entries` as ``(link, primitive or None, link, primitive or
    None)`` with the lower link first (a (link, link) pair: both primitives None), checked
    against ``arm``: ValueError naming ``name`` when a link or primitive is not one of its."""
    out = []
    for k, e in enumerate(entries):
        a, pa, b, pb = (e[0], None, e[1], None) if len(e) == 2 else tuple(e)
        what = f"{name}[{k}] = {tuple(e)!r}"
        if not (0 <= a < arm.n and 0 <= b < arm.n):
            raise ValueError(f"{name}: links must lie in 0..{arm.n - 1}, got {tuple(e)!r}")
        _check_link(arm, a, pa, what)
        _check_link(arm, b, pb, what)
        out.append((a, pa, b, pb) if a <= b else (b, pb, a, pa))
    return tuple(out)


def arm_pair_entries(value: Any, name: str = "arm_pairs_excluded") -> tuple[tuple, ...]:
    """``value`` as arm-pair entries: 4-tuples ``(link, primitive or None, other link, other
    primitive or None)`` or 6-tuples ``(arm, link, primitive or None, other arm, other link,
    other primitive or None)`` (cart indices). TypeError / ValueError naming ``name``."""
    out = []
    for i, e in enumerate(_entries(value, name)):
        e = tuple(e)
        if len(e) == 4:
            out.append((_index(e[0], f"{name}[{i}] link", False),
                        _index(e[1], f"{name}[{i}] primitive", True),
                        _index(e[2], f"{name}[{i}] other link", False),
                        _index(e[3], f"{name}[{i}] other primitive", True)))
        elif len(e) == 6:
            a = _index(e[0], f"{name}[{i}] arm", False)
            b = _index(e[3], f"{name}[{i}] other arm", False)
            if a == b:
                raise ValueError(f"{name}[{i}] = {e!r} names arm {a} twice")
            out.append((a, _index(e[1], f"{name}[{i}] link", False),
                        _index(e[2], f"{name}[{i}] primitive", True), b,
                        _index(e[4], f"{name}[{i}] other link", False),
                        _index(e[5], f"{name}[{i}] other primitive", True)))
        else:
            raise ValueError(f"{name}[{i}] must be (link, primitive, other link, other "
                             f"primitive) or (arm, link, primitive, other arm, other link, "
                             f"other primitive) (primitives may be None), got {e!r}")
    return tuple(out)


def cart_of(arm: Any, other: Any) -> tuple[Any, int, int] | None:
    """``(cart, i, j)`` when both arms belong to one cart (``arm.cart``, a DaVinci), with
    their indices in it; else None."""
    cart = getattr(arm, "cart", None)
    if cart is None or getattr(other, "cart", None) is not cart:
        return None
    i, j = cart.arm_index(arm), cart.arm_index(other)
    if i is None or j is None:
        return None
    return cart, i, j


def _check_cart_entries(entries: tuple, cart: Any, name: str) -> None:
    """Every 6-tuple of ``entries`` names arms of ``cart`` and links and primitives they
    have, whether or not it applies to the pair at hand (a typo would otherwise leave the
    pair it meant with its rows, silently); ValueError naming ``name``."""
    arms = list(cart.arms)
    for k, e in enumerate(entries):
        if len(e) != 6:
            continue
        what = f"{name}[{k}] = {e!r}"
        for a in (e[0], e[3]):
            if a >= len(arms):
                raise ValueError(f"{what} names arm {a}, but the cart has {len(arms)} arms "
                                 f"(0..{len(arms) - 1})")
        _check_link(arms[e[0]], e[1], e[2], what)
        _check_link(arms[e[3]], e[4], e[5], what)


def pair_exclusions(entries: tuple, arm: Any, other: Any, name: str = "arm_pairs_excluded"
                    ) -> tuple[tuple, ...]:
    """The ``(link, primitive, other link, other primitive)`` exclusions of :func:`arm_pair_entries`
    ``entries`` that apply between ``arm`` and ``other`` (first two entries on ``arm``): every
    4-tuple, and each 6-tuple naming these two arms of their common cart, turned round when it
    names them the other way. ValueError naming ``name`` when an applying entry names a link
    or primitive one of the arms does not have. A 6-tuple for arms of no common cart never
    applies (the pair gets its rows)."""
    out = []
    where = None
    for k, e in enumerate(entries):
        if len(e) == 4:
            ex = e
        else:
            if where is None:
                where = cart_of(arm, other) or ()
                if where:
                    _check_cart_entries(entries, where[0], name)
            if not where:
                continue
            _, i, j = where
            if (e[0], e[3]) == (i, j):
                ex = (e[1], e[2], e[4], e[5])
            elif (e[0], e[3]) == (j, i):
                ex = (e[4], e[5], e[1], e[2])
            else:
                continue
        what = f"{name}[{k}] = {e!r}"
        _check_link(arm, ex[0], ex[1], what)
        _check_link(other, ex[2], ex[3], what)
        out.append(ex)
    return tuple(out)
