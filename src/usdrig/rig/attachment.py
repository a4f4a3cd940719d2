"""How far a joint can turn before its parts come apart from its parent's.

A rigid multi-part model can only bend where its parts meet in a way that
allows it: a part hinged where it touches its parent swings freely about that
hinge, but a cuff around a leg, a shoe over an ankle or a toy's arm sunk into its
torso opens at the rim as soon as it swings. Retargeting a human clip onto
such a toy asks for swings of up to 133 degrees there (the Kenney mini's
T-pose arms hung down by a walk, its cuffs turned like toes).

For every joint and its parent we keep the *meeting pairs*: the joint's
surface samples nearest its parent's parts (within the contact distance of the
closest one) and, for each, its nearest sample of the parent. A turn R of the
joint about its pivot p moves a child sample c to ``p + R (c - p)``; the pair
*opens* by ``|p + R (c - p) - q| - |c - q|``. The joint holds while the pairs
that open least (the ``ATTACHMENT_QUANTILE`` quantile) open by at most
``ATTACHMENT_TOLERANCE`` of the model's height: a hinge on the contact keeps
the pairs on its axis closed, a swing about a point away from every contact
opens them all.

What opens, by default, is what a viewer sees open: the child's point lifting
off the parent's surface, measured along the parent's outward normal at q,
``n.(p + R (c - p) - q)`` beyond where it was at rest. A point that sinks into
the parent or slides along its surface hides or stays on it. The reason is
the toys: a T-posed arm set flush against a torso's side, or sunk into it,
hangs down by turning about its shoulder, and its inner face then slides down
the torso's side or sinks into it; nothing comes apart, yet every meeting
point drifts from its partner, so counting material points held those arms
out at 60 degrees (docs/mapping.md has the measurements). Where the normals
are not known (vertex samples) or with ``normals=None`` the pairs are material
points, as in ``rigeval.py``: the distance between the two, ``|p + R (c - p)
- q| - |c - q|``, opens, and a part sliding over its parent (a twist about a
sleeve's axis) opens its pairs too.

:func:`limit_rotations` scales each frame's turn (its rotation angle, the axis
kept) down to the largest fraction in [0, 1] that holds, in closed form.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from usdrig import tolerances
from usdrig.core.rotations import axis_angle_matrices, matrix_to_quaternion, mul33
from usdrig.core.shape import in_middle, limb_axis

__all__ = ["MeetingPairs", "held_at_its_end", "limit_rotations", "meeting_pairs", "opening"]

# Share of the allowed angle a limited turn takes (see limit_rotations).
_MARGIN = 0.98


@dataclass(frozen=True)
class MeetingPairs:
    """Where a joint's parts meet its parent's, in the rig frame (rest pose)."""

    child: np.ndarray  # (n, 3) samples of the joint's parts
    parent: np.ndarray  # (n, 3) the nearest sample of the parent's parts to each
    rest: np.ndarray  # (n,) their distance at rest
    # (n, 3) the parent's outward unit normal at each parent sample (0: unknown)
    normal: np.ndarray | None = None


def meeting_pairs(
    points: np.ndarray,
    joint_of_point: np.ndarray,
    parents: np.ndarray,
    contact: float,
    reach: float,
    max_pairs: int | None = None,
    normals: np.ndarray | None = None,
) -> tuple[MeetingPairs | None, ...]:
    """Meeting pairs of every joint with its parent (None: the root, or nothing within *reach*).

    Parameters
    ----------
    points : (S, 3) surface samples
    joint_of_point : (S,) the joint that moves each sample
    parents : (K,) parent joint of each joint, -1 for the root
    contact : the contact distance: a pair is kept if within the closest pair's distance plus this
    reach : parts farther apart than this have nothing to hold
    max_pairs : at most this many pairs per joint, evenly spread over the kept ones
    normals : (S, 3) the samples' unit normals (0 for vertex samples); with them a
        pair holds while the child's point does not lift off the parent's surface
        (it may sink in or slide along it), see :func:`limit_rotations`
    """
    if max_pairs is None:
        max_pairs = tolerances.ATTACHMENT_PAIRS
    k = parents.shape[0]
    order = np.argsort(joint_of_point, kind="stable")
    bounds = np.searchsorted(joint_of_point[order], np.arange(k + 1))
    mine = [order[bounds[j] : bounds[j + 1]] for j in range(k)]
    out: list[MeetingPairs | None] = []
    trees: dict[int, cKDTree] = {}
    outward: dict[int, np.ndarray] = {}
    for j in range(k):
        p = int(parents[j])
        if p < 0 or mine[j].size == 0 or mine[p].size == 0:
            out.append(None)
            continue
        if p not in trees:
            trees[p] = cKDTree(points[mine[p]])
        c = points[mine[j]]
        d, i = trees[p].query(c)
        gap = float(d.min())
        if gap > reach:
            out.append(None)
            continue
        keep = np.flatnonzero(d <= gap + contact)
        if keep.size > max_pairs:
            keep = keep[np.linspace(0, keep.size - 1, max_pairs).round().astype(np.int64)]
        nq = None
        if normals is not None:
            if p not in outward:
                outward[p] = _outward(points[mine[p]], normals[mine[p]])
            nq = outward[p][i[keep]]
        out.append(MeetingPairs(c[keep], points[mine[p]][i[keep]], d[keep], nq))
    return tuple(out)


def held_at_its_end(
    pairs: MeetingPairs, pivot: np.ndarray, points: np.ndarray, contact: float
) -> MeetingPairs:
    """The pairs that hold a limb lying along its parent where it is held.

    A limb at least ``LIMB_ALONG_ELONGATION`` times as long as thick
    (*points*: its surface samples), whose meeting pairs run along a strip of
    at least ``LIMB_ALONG_SPAN`` of its length and whose *pivot* is at an end
    of it (outside the middle half: the rig held it at its end,
    :func:`usdrig.rig.tree.build_tree`), rests against its parent along the
    strip and is held only at the pivot: an arm hanging flush against a
    torso's side lifts off it as it swings out, as an arm does from a body.
    Its pairs level with the pivot along the limb (within *contact*, the
    contact distance, or the nearest if none is) are kept: the line across
    its side at its end, on which a swing out turns and along which a swing
    forward slides. Any other joint's pairs are returned as they are.
    Counted along the whole strip, they had held a toy's arm, swinging out
    from its top, 74 degrees short of the kick's guard.
    """
    ax = limb_axis(points) if pairs.child.shape[0] >= 2 else None
    if ax is None:
        return pairs
    tp = ax.along(pairs.child)
    if float(np.ptp(tp)) < tolerances.LIMB_ALONG_SPAN * (ax.hi - ax.lo):
        return pairs  # a ring round one place of the limb: it is held there
    if in_middle(float(ax.at(pivot))):
        return pairs  # held in its middle: every pair holds it
    at = float(ax.along(pivot))
    off = np.abs(tp - at)
    keep = np.flatnonzero(off <= max(contact, float(off.min())))
    normal = None if pairs.normal is None else pairs.normal[keep]
    return MeetingPairs(pairs.child[keep], pairs.parent[keep], pairs.rest[keep], normal)


def opening(rotations: np.ndarray, pivot: np.ndarray, pairs: MeetingPairs) -> np.ndarray:
    """(F,) how far the meeting pairs open under each turn: the ATTACHMENT_QUANTILE quantile.

    rotations : (F, 3, 3) the joint's turn relative to its parent (identity at rest)

    A pair with the parent's normal opens by how far its child point lifts off
    the parent's surface (beyond where it was at rest), one without by how
    much farther apart its two points are than at rest.
    """
    rel = pairs.child - pivot  # (n, 3)
    moved = rotations @ rel.T  # (F, 3, n)
    off = moved + (pivot - pairs.parent).T[None]  # (F, 3, n): child point minus parent point
    gap = np.linalg.norm(off, axis=1) - pairs.rest  # (F, n)
    if pairs.normal is not None:
        known = np.einsum("ni,ni->n", pairs.normal, pairs.normal) > 0.5
        s0 = np.einsum("ni,ni->n", pairs.normal, pairs.child - pairs.parent)
        lift = np.einsum("fin,ni->fn", off, pairs.normal) - np.maximum(s0, 0.0)
        gap = np.where(known[None], lift, gap)
    kth = _pairs_to_hold(gap.shape[1]) - 1
    return np.partition(gap, kth, axis=1)[:, kth]


def _pairs_to_hold(n: int) -> int:
    """How many of n meeting pairs must hold: the ATTACHMENT_QUANTILE quantile, 1 to n."""
    return min(n - 1, int(tolerances.ATTACHMENT_QUANTILE * (n - 1) + 0.5)) + 1


def limit_rotations(
    parent: np.ndarray,
    child: np.ndarray,
    pivot: np.ndarray,
    pairs: MeetingPairs,
    tolerance: float,
    stride: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """A joint's turns scaled down (angle only) until its meeting pairs open by at most *tolerance*.

    parent, child : (F, 3, 3) world rotations of the parent and of the joint; the
        turn is ``parent^T child`` (identity at rest)

    Returns the joint's limited (F, 3, 3) world rotations and the (F,) fraction
    of each turn kept.

    Exact, without iterations. A turn by angle x about the unit axis k takes
    a = c - p to ``a cos x + (k x a) sin x + k (k.a)(1 - cos x)``; with
    b = q - p, pair i stays within ``rest_i + tolerance`` while
    ``A_i sin x + C_i (1 - cos x) >= h_i``, where ``A_i = k.(a x b)``,
    ``C_i = (k.a)(k.b) - a.b`` and ``h_i = (rest_i^2 - (rest_i + tolerance)^2) / 2 < 0``
    (it holds at x = 0). With ``R sin(x - d) = A sin x - C cos x`` the first x
    where it stops holding is where ``sin(x - d) = (h - C) / R`` first comes after
    x = 0 (never, if the right side is below -1). The turn holds while at least
    ``m`` pairs do (m from ATTACHMENT_QUANTILE), so it may go as far as the m-th
    largest of those first angles; a limited turn takes _MARGIN of it. A pair
    with the parent's normal n holds while its child point does not lift off:
    the same form with ``b = -n`` and ``h = min(s0, 0) - tolerance``
    (:func:`_constraints`).

    With ``stride`` > 1 the angle allowed is found at every stride-th frame
    (and the last) and interpolated between: a clip's turns change little from
    one frame to the next at 120 fps (retargeting passes the stride that
    samples 30 times a second). With ``stride`` 1 every turn returned holds.
    """
    f = child.shape[0]
    keep = np.ones(f)
    if f == 0:
        return child, keep
    a = pairs.child - pivot  # (n, 3)
    n = a.shape[0]
    need = _pairs_to_hold(n)
    b, norms, h = _constraints(a, pairs, pivot, tolerance)
    aa, ab = np.einsum("ni,ni->n", a, a), np.einsum("ni,ni->n", a, b)
    # A pair at distance |a| from the pivot moves by at most 2 |a| sin(x / 2) under a
    # turn by x: turns smaller than the need-th largest such safe angle hold
    # whatever their axis, and are told apart by their trace alone.
    lever = np.sqrt(aa)
    safe = np.sort(2.0 * np.arcsin(np.minimum(1.0, tolerance / np.maximum(2.0 * lever, 1e-300))))
    turns = mul33(parent, child, transpose_a=True)
    trace = turns[:, 0, 0] + turns[:, 1, 1] + turns[:, 2, 2]
    step = max(1, int(stride))
    sampled = np.arange(0, f + step - 1, step)
    sampled[-1] = f - 1  # and the last frame
    maybe = sampled[trace[sampled] < 1.0 + 2.0 * np.cos(safe[n - need])]
    if maybe.size == 0:
        return child, keep
    # Pair i holds while b.(R a) >= (|a|^2 + |b|^2 - (rest + tolerance)^2) / 2, and
    # b.(R a) = sum_jk R_jk b_j a_k: one matrix product checks every turn.
    outer = np.ascontiguousarray((b[:, :, None] * a[:, None, :]).reshape(n, 9).T)
    turn = turns[maybe]
    held = turn.reshape(-1, 9) @ outer >= norms
    fails = held.sum(axis=1) < need
    bad = maybe[fails]
    if bad.size == 0:
        return child, keep
    theta = np.arccos(np.clip(0.5 * (trace - 1.0), -1.0, 1.0))  # (F,) in [0, pi]
    k = _axes(turn[fails])
    # The per-pair angles in float32: a millionth of a radian is plenty.
    big_a = (k @ np.cross(a, b).T).astype(np.float32)  # (B, n)
    big_c = ((k @ a.T) * (k @ b.T) - ab).astype(np.float32)
    h = h.astype(np.float32)
    r = np.sqrt(big_a * big_a + big_c * big_c)
    d = np.arctan2(big_c, big_a)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = (h - big_c) / r
    never = ~(u >= -1.0)  # also r == 0: the pair does not move
    s = np.arcsin(np.clip(u, -1.0, 1.0))
    two_pi = np.float32(2.0 * np.pi)
    first = np.float32(np.pi) - s + two_pi * np.floor((-d - s) / two_pi) + d
    np.maximum(first, 0.0, out=first)
    first[never] = np.inf
    allowed = theta[sampled]  # turns that hold may go at least as far as they do
    at = np.searchsorted(sampled, bad)
    allowed[at] = np.minimum(
        theta[bad], _MARGIN * np.sort(first, axis=1)[:, n - need].astype(np.float64)
    )  # the need-th largest
    if step > 1:  # (with stride 1 every frame is sampled)
        allowed = np.interp(np.arange(f), sampled, allowed)
    lim = np.flatnonzero(theta > allowed)
    keep[lim] = allowed[lim] / theta[lim]
    out = child.copy()
    out[lim] = mul33(parent[lim], _scaled(turns[lim], theta[lim], keep[lim]))
    return out, keep


def _outward(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """A joint's sample normals, flipped if most point towards its parts' centre.

    Triangle winding gives a normal's sign; a mesh wound the other way round
    would otherwise let its children lift off it and hold them back from
    sinking in. Vertex samples (zero normals) stay zero: their pairs keep the
    distance rule.
    """
    side = np.einsum("ni,ni->n", points - points.mean(axis=0), normals)
    return -normals if np.count_nonzero(side < 0.0) > np.count_nonzero(side > 0.0) else normals


def _constraints(
    a: np.ndarray, pairs: MeetingPairs, pivot: np.ndarray, tolerance: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each pair's constraint ``b.(R a) >= norm``, and h of its closed form.

    A pair holds while its distance stays within ``rest + tolerance``:
    ``b = q - p``, ``norm = (|a|^2 + |b|^2 - (rest + tolerance)^2) / 2``,
    ``h = (rest^2 - (rest + tolerance)^2) / 2``. With the parent's outward
    normal n at q known, only separation counts: the child point may sink into
    the parent or slide along it, but not rise out of it by more than
    *tolerance* (beyond where it was at rest, if outside): ``n.(p + R a - q) <=
    max(s0, 0) + tolerance`` with ``s0 = n.(c - q)``, that is ``b = -n``,
    ``norm = -(n.(q - p) + max(s0, 0) + tolerance)``, ``h = min(s0, 0) - tolerance``.
    """
    b = pairs.parent - pivot
    reach = (pairs.rest + tolerance) ** 2
    norms = 0.5 * (np.einsum("ni,ni->n", a, a) + np.einsum("ni,ni->n", b, b) - reach)
    h = 0.5 * (pairs.rest**2 - reach)
    if pairs.normal is not None:
        nq = pairs.normal
        s0 = np.einsum("ni,ni->n", nq, pairs.child - pairs.parent)
        known = np.einsum("ni,ni->n", nq, nq) > 0.5
        b = np.where(known[:, None], -nq, b)
        norms = np.where(
            known,
            -(np.einsum("ni,ni->n", nq, pairs.parent - pivot) + np.maximum(s0, 0) + tolerance),
            norms,
        )
        h = np.where(known, np.minimum(s0, 0.0) - tolerance, h)
    return b, norms, h


def _scaled(turns: np.ndarray, theta: np.ndarray, frac: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations by frac * theta about the axes of *turns* (angles theta).

    With K the unit axis's cross-product matrix, R = I + sin(t) K + (1 - cos(t)) K^2,
    so K sin(t) = (R - R^T) / 2 and K^2 (1 - cos(t)) = (R + R^T) / 2 - I: the
    scaled turn is I + (sin(ft) / sin(t)) (R - R^T) / 2 + ((1 - cos(ft)) / (1 - cos(t)))
    ((R + R^T) / 2 - I), no axis needed. Within 0.1 rad of a half turn sin(t) is too
    small for that; those take their axis from the quaternion.
    """
    ang = theta * frac
    with np.errstate(divide="ignore", invalid="ignore"):
        ks = np.sin(ang) / np.sin(theta)
        kk = (1.0 - np.cos(ang)) / (1.0 - np.cos(theta))
    # = ks (R - R^T) / 2 + kk ((R + R^T) / 2 - I) + I, gathered per term.
    out = (0.5 * (ks + kk))[:, None, None] * turns
    out += (0.5 * (kk - ks))[:, None, None] * np.swapaxes(turns, 1, 2)
    out.reshape(-1, 9)[:, ::4] += (1.0 - kk)[:, None]  # the diagonal
    near = np.flatnonzero(theta > np.pi - 0.1)
    if near.size:
        out[near] = axis_angle_matrices(_axes(turns[near]), ang[near])
    return out


def _axes(turns: np.ndarray) -> np.ndarray:
    """(N, 3) unit rotation axes of (N, 3, 3) rotations (any unit vector for the identity)."""
    q = matrix_to_quaternion(turns)  # x, y, z, w; w >= 0
    v = q[:, :3]
    return v / np.maximum(np.sqrt(np.einsum("ni,ni->n", v, v)), 1e-300)[:, None]
