"""Every tolerance and weight of usdrig, in one place, with where its value comes from."""

from __future__ import annotations

# Welding tolerance for component islands, relative to the bounding-box
# diagonal. 1e-6 is the tolerance the shared test manifest's `parts` counts
# were measured with (../shared/data/README.md); seams duplicate vertices at
# identical positions, so anything that small welds seams and nothing else.
WELD_RELATIVE: float = 1e-6

# BVH numbers are parsed as float64; world positions are compared in tests to
# 1e-4 of the skeleton height (issue requirement), so no tolerance is needed
# in the reader itself.

# Rotation quaternions written to USD must be unit length; UsdSkel normalises
# on read, but validators flag drift beyond this.
QUAT_UNIT_TOL: float = 1e-5

# Edge-collapse cost weights, C = w1 * C_shape + w2 * C_sample: the paper's
# values (Bharaj et al. 2012, section 3.3).
COLLAPSE_W1: float = 1.0
COLLAPSE_W2: float = 0.1

# Betweenness centrality for the root choice is estimated from this many
# shortest-path trees (all nodes on graphs up to this size, so exact up to
# ties on every shared character model; sampled on the 10,000-part series).
BETWEENNESS_SOURCES: int = 512
