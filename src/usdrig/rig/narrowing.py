"""Limbs leaving a trunk where its silhouette narrows.

A model built of many interpenetrating parts (BrainStem: 391 parts, rings
inside balls inside shells) gives the contact graph no cut where its artist
put a shoulder: the collapse merges half a chest with the arm beside it into
one cluster, and the arm then stays T-posed with the chest. The shape as a
whole still shows the shoulder: going out from the mirror plane, the chest's
cross-section is thick and the arm's, past the shoulder, is less than half of
it for the rest of the way.

:func:`lateral_limbs` finds such clusters: on one side of the mirror plane,
reaching it (a piece of the trunk), whose profile away from the plane narrows
for good to at most ``NARROWING_RATIO`` of the thickest cross-section nearer
the plane, and whose part beyond is a limb (longer than thick by
``MAPPING_LIMB_ELONGATION``). It returns groups for
:func:`usdrig.rig.clustering.collapse`'s *apart*: the components whose centres
lie nearer the plane than the narrowing on one side, those beyond on the other,
so that the collapse, run again, never joins them. Only the lateral direction
is read: arms leave a trunk sideways in the rest poses of rigging (T and A);
legs leave it downwards and are not split here.
"""

from __future__ import annotations

import numpy as np

from usdrig import tolerances


def lateral_limbs(
    labels: np.ndarray,
    samples: np.ndarray,
    sample_component: np.ndarray,
    centroids: np.ndarray,
    areas: np.ndarray,
    axis: int,
    mid: float,
    height: float,
    preset: np.ndarray | None = None,
) -> np.ndarray | None:
    """Apart groups (``2 * group + side`` per component, -1 none), or None if no split.

    Parameters
    ----------
    labels : (C,) cluster of each component (a first collapse)
    samples : (S, 3) surface samples; sample_component : (S,) their component
    centroids : (C, 3), areas : (C,) of the components
    axis, mid : the mirror plane ``x[axis] = mid`` (:func:`usdrig.rig.symmetry.mirror_plane`)
    height : the model's height (bins and reach are fractions of it)
    preset : (C,) rigid group of each component (-1 none): a group stays on one side
    """
    if axis < 0 or height <= 0:
        return None
    n = labels.shape[0]
    offset = centroids[:, axis] - mid
    if preset is not None and (preset >= 0).any():
        # a rigid group of the file is judged by its centre, and goes whole
        grouped = preset >= 0
        _ids, g = np.unique(preset[grouped], return_inverse=True)
        w = np.maximum(areas[grouped], 1e-30)
        offset[grouped] = (np.bincount(g, w * offset[grouped]) / np.bincount(g, w))[g]
    apart = np.full(n, -1, np.int64)
    group = 0
    other = [a for a in range(3) if a != axis]
    width = tolerances.NARROWING_BIN * height
    # each cluster's members and samples, in one pass over each
    by_label = np.argsort(labels, kind="stable")
    cut_m = np.flatnonzero(np.diff(labels[by_label])) + 1
    sample_label = labels[sample_component]
    by_sample = np.argsort(sample_label, kind="stable")
    cut_s = np.searchsorted(sample_label[by_sample], labels[by_label][np.r_[0, cut_m]])
    cut_s = np.r_[cut_s, sample_label.shape[0]]
    for g, members in enumerate(np.split(by_label, cut_m)):
        if members.size < 2:
            continue
        pts = samples[by_sample[cut_s[g] : cut_s[g + 1]]]
        side = np.sign(np.average(offset[members], weights=np.maximum(areas[members], 1e-30)))
        if side == 0:
            continue
        out = side * (pts[:, axis] - mid)
        if out.min() > tolerances.NARROWING_PLANE_REACH * height or out.max() <= 0:
            continue  # not a piece of the trunk
        cut = narrowing_start(out, pts[:, other], width)
        if cut is None:
            continue
        beyond = members[side * offset[members] >= cut]
        nearer = members[side * offset[members] < cut]
        if beyond.size == 0 or nearer.size == 0:
            continue
        apart[nearer] = 2 * group
        apart[beyond] = 2 * group + 1
        group += 1
    return apart if group else None


def narrowing_start(out: np.ndarray, across: np.ndarray, width: float) -> float | None:
    """Where a profile away from the plane narrows for good, or None.

    *out* is each sample's distance out from the plane, *across* its two other
    coordinates. Bins of *width* with at least three samples measure a
    thickness (the mean extent of the two other coordinates); the cut is the
    first bin from which every bin out is at most ``NARROWING_RATIO`` of the
    thickest bin before it, with at least two bins before it and the part
    beyond longer than ``MAPPING_LIMB_ELONGATION`` times its thickness.
    """
    lo = max(float(out.min()), 0.0)
    b = np.floor((out - lo) / width).astype(np.int64)
    keep = out >= lo
    bins, thick = [], []
    for i in np.unique(b[keep]).tolist():
        sel = b == i
        if sel.sum() < 3:
            continue
        ext = np.ptp(across[sel], axis=0)
        bins.append(i)
        thick.append(float(ext.mean()))
    if len(bins) < 3:
        return None
    thick_a = np.asarray(thick)
    # suffix max: the thickest bin from each bin out
    suffix = np.maximum.accumulate(thick_a[::-1])[::-1]
    prefix = np.maximum.accumulate(thick_a)
    for j in range(2, len(bins)):
        if suffix[j] <= tolerances.NARROWING_RATIO * prefix[j - 1]:
            start = lo + bins[j] * width
            length = float(out.max()) - start
            if length >= tolerances.MAPPING_LIMB_ELONGATION * suffix[j]:
                return start
            return None
    return None


def mirrored_groups(apart: np.ndarray, twins: np.ndarray) -> np.ndarray:
    """*apart* with every grouped component's mirror twin in the mirrored group.

    :func:`lateral_limbs` reads each side's cluster on its own, and the two
    sides' clusters are alike but not equal (BrainStem: 82 and 60 components
    for its two chest-and-arm halves), so 27 of its grouped components had a
    twin in no group, and the collapse could not give the two sides the same
    joints. A twin joins the group its side's twins mostly fall in (a group
    of its own when none does), on the same side of the cut: nearer the plane
    or beyond.
    """
    out = apart.copy()
    grouped = np.flatnonzero(apart >= 0)
    if grouped.size == 0:
        return out
    group = apart // 2
    fresh = int(group[grouped].max()) + 1
    image: dict[int, int] = {}
    for g in np.unique(group[grouped]).tolist():
        members = grouped[group[grouped] == g]
        tw = twins[members]
        tw = tw[tw >= 0]
        theirs = group[tw][apart[tw] >= 0]
        theirs = theirs[theirs != g]
        if theirs.size:
            image[g] = int(np.bincount(theirs).argmax())
        else:
            image[g] = fresh
            fresh += 1
    for a in grouped.tolist():
        t = int(twins[a])
        if t >= 0 and t != a and out[t] < 0:
            out[t] = 2 * image[int(group[a])] + int(apart[a] % 2)
    return out
