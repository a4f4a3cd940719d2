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

# Surface sampling and contact graph (method section 2).
# Samples per squared bounding-box diagonal of surface area, so the sample
# spacing (about diagonal / sqrt(density) = 0.41 % of it, below the contact
# distance) keeps one ratio to epsilon on every model. BrainStem.glb (surface
# 0.985 diagonal^2) gets 59,129 area-proportional samples, 66,495 with the
# floor below, near the method's "about 63k"; 15k to 120k measured on four
# shared models in docs/contact.md: 60k is where the spacing drops below 0.5 %.
SAMPLE_DENSITY: float = 60_000.0
# Samples at least on every component with area: area-proportional sampling
# alone leaves tiny parts empty (method section 2). 64 is the floor of the
# method's BrainStem measurement and of rigeval.py's part samples.
SAMPLE_MIN_PER_COMPONENT: int = 64
# Cap on the area-proportional samples of one model: bounds time and memory
# for models with very much surface (about 2 s of contact graph per million
# samples, measured on the synthetic combs of benchmarks/bench_contact.py).
SAMPLE_MAX: int = 2_000_000
# A fixed total of area-proportional samples instead of the density above;
# None, the default, samples by density (a fixed total makes the spacing
# depend on how much surface a model has per squared diagonal: 0.69 to 3.8 on
# the shared models, docs/contact.md).
SAMPLE_BUDGET: int | None = None
# Contact distance, relative to the bounding-box diagonal. The paper's 0.01 %
# is far too small for point samples. 0.5 % is what rigeval.py measures cuts
# with, so our contact graph is the one the rig is judged on; see
# docs/contact.md for the table over six shared models.
CONTACT_EPSILON: float = 0.005

# Collapse readings (docs/rigging.md has the measurements behind each value).
# A contact where at least this fraction of the smaller side's samples lie
# within epsilon of the other part is an attachment (a bolt on a plate), and
# collapses.
ATTACH_FRACTION: float = 0.4
# Low-resolution graph only (A.3, A.4): nodes below this fraction of the total
# area and edges shorter than this fraction of the diagonal collapse.
LOW_RES_MIN_AREA: float = 0.02
LOW_RES_MIN_LENGTH: float = 0.05

# Mirror symmetry (usdrig.rig.symmetry): a part's reflected centre must land within
# this fraction of the diagonal of a part whose area is within SYMMETRY_AREA
# (relative) of its own; a model is symmetric when parts holding at least
# SYMMETRY_MIN_AREA of the surface have twins (or sit on the plane).
SYMMETRY_TOLERANCE: float = 0.01
SYMMETRY_AREA: float = 0.1
SYMMETRY_MIN_AREA: float = 0.5

# A model is taken to face along its conventional left-right axis (a glTF
# character turned to face +X) only when the mirror plane across its
# conventional front axis maps this much more of its surface onto twins than
# the plane across its left-right axis (usdrig.motion.trees.model_facing). On
# the 17 shared characters, all facing +Z, the conventional plane wins by 0.09
# (the Barbarian: 0.727 against 0.633) to 0.85 of the area; the tank's hull
# scores 0.999 across Z and 0.86 across X and keeps its facing too.
FACING_PLANE_MARGIN: float = 0.25
# Its feet then say which way it faces: the lowest FACING_FEET_BAND of its
# height (the soles) reach further forward than the band above, up to 30 %,
# by at least FACING_FEET_LEAN of the height. Measured on the 17 shared
# characters as they stand (facing +Z): 13 lean forward by 0.025 to 0.143 of
# their height; the Quaternius platformer character (0.0), Enemy_Large
# (-0.008) and the flying robot (-0.015, it has no feet) do not tell, and the
# Bee leans back (-0.05: its sting hangs lower than its feet). Sideways
# (along X) they lean by at most 0.0021 of the height but for the Kenney
# platformer character (0.019), so feet leaning sideways by FACING_FEET_LEAN
# and forward by at most half as much also turn a model whose plane across
# its conventional front axis maps more than the other, short of the margin.
FACING_FEET_BAND: float = 0.05
FACING_FEET_LEAN: float = 0.02

# A.1 between two parts on the mirror plane still applies when they are
# nested: centres closer than this fraction of the sum of their
# sphere-equivalent radii (a head's inner and outer shell). On the shared
# characters the on-plane junction pairs below 0.25 were in one artist group
# in 8 cases of 9, the pairs above 0.3 mostly cuts; 0.25 lifted Kenney mini's
# ARI from 0.12 to 0.31 and lost no cut elsewhere (docs/rigging.md). Only
# parts of similar area nest (the smaller at least half the larger).
NESTED_FRACTION: float = 0.25

# A mirrored part with one neighbour, on the mirror plane, and at most this
# fraction of that neighbour's area (an ear or an eye on a head) collapses into
# it despite the symmetry rule. 0.05 lifted Kenney mini's ARI from 0.31 to 0.87
# and the Quaternius platformer's from 0.0 to 0.27, and lost no cut on the
# characters; applying it to every leaf, not only mirrored ones on the plane,
# merged Tank.glb's wheels (20 joints to 5; docs/rigging.md).
LEAF_RATIO: float = 0.05

# A limb cluster at least this many times as long as thick that another part
# meets in the middle half of its length lies along that part; the joint tree
# takes the edge at its end first (usdrig.rig.tree.build_tree's points).
LIMB_ALONG_ELONGATION: float = 1.5
# ...along a strip of its side: its samples in contact span at least this share
# of its length (half: a ring round an arm sunk into a torso spans a thickness).
LIMB_ALONG_SPAN: float = 0.5
# A limb lying along the trunk hangs, and pivots at its higher end, when its
# axis rises at least this much (sine of 30 degrees); one lying sideways (a
# tank's track along its hull) keeps its pivot.
LIMB_ALONG_HANGING: float = 0.5
# ...and one with no joint below it only when it hangs within 30 degrees of
# straight down (cosine 0.87): George's chest plates, leaves lying
# aslant on its chest (0.66), had turned about their top corners and taken the
# dance's arms.
LIMB_ALONG_HANGING_LEAF: float = 0.866

# Joint mapping (usdrig.motion.mapping): node-cost weights a1..a5 of position,
# relative position along the branch, degree centrality, betweenness and area
# share, from the paper (Bharaj et al. 2012, section 3.4: 10.0, 2.0, 0.2, 1.0, 0.5).
MAPPING_WEIGHTS: tuple[float, float, float, float, float] = (10.0, 2.0, 0.2, 1.0, 0.5)
# Ours: a rig branch pays MAPPING_SIDE_PENALTY times a1 (a whole height of
# distance) for an animation branch whose tip is not on the same side of the
# mirror plane (left, right, or on it: |x| within MAPPING_SIDE_MARGIN of the
# height). Without it BrainStem's right leg took the CMU walk's left leg in a
# mid-stride pose, and Leela's cockpit (no arms) took Bandai's right arm.
MAPPING_SIDE_MARGIN: float = 0.02
MAPPING_SIDE_PENALTY: float = 1.0
# Ours: a rig joint whose parts reach at least this fraction as far on one side
# of the mirror plane as on the other straddles it: it is on the plane whatever
# its tip (usdrig.motion.trees.rig_sides).
MAPPING_STRADDLE: float = 0.5
# Ours: legs carry a body to the ground. A rig joint whose parts come within
# MAPPING_GROUND_REACH of the height of the model's lowest point (rest pose),
# and a clip joint with an end site that close to the lowest end site of the
# clip's standing reference pose, reach the ground. A rig branch pays
# MAPPING_GROUND_PENALTY times a1 for a clip branch that does not agree (a
# toy's short arms, their hands at a third of its height, are not legs because
# they are low; its one-part body and legs is not an arm), and the mapping is
# rooted where the grounded joints meet (usdrig.motion.animate.mapping_root).
# 5 %: a sole is flat to within that on the shared characters, and a hand
# hanging at the side (the lowest non-foot part of any of them) stays above it.
MAPPING_GROUND_REACH: float = 0.05
MAPPING_GROUND_PENALTY: float = 1.0
# Clip poses the mapping tries besides the reference pose (usdrig.motion.animate).
# Ours: among rig limbs competing for one clip limb (branches the
# low-resolution tree folded into its root), one with less than this share of
# the largest one's surface is an attachment (an eye, a pad), not the limb.
MAPPING_MINOR_LIMB: float = 0.25
# Ours: a rig limb's geometry (its first joint's subtree) must be at least this
# much longer along its longest principal axis than along its shortest: a ball
# measures 1.04 (from the support points), the shortest limb of the shared
# characters (a Kenney mini's leg) 1.39 (usdrig.motion.trees.subtree_elongation).
MAPPING_LIMB_ELONGATION: float = 1.2
# Ours (usdrig.rig.narrowing): a cluster on one side of the mirror plane that
# reaches within NARROWING_PLANE_REACH of the height of it is a piece of the
# trunk; measured out from the plane in bins of NARROWING_BIN of the height,
# where its cross-section stays at most NARROWING_RATIO of the thickest one
# nearer the plane, a limb leaves it (BrainStem's chest, 0.2 of its height
# thick, and arm, 0.07 to 0.10 past the shoulder).
NARROWING_PLANE_REACH: float = 0.02
NARROWING_BIN: float = 0.02
NARROWING_RATIO: float = 0.6
MAPPING_POSES: int = 5
# Ours: a clip leg's first joint whose bone leaves the rig leg more than this
# many degrees beyond the second joint's bone does not take the rig leg's first
# joint (CMU's hip joint leaves the hips 42 degrees off its thigh; the Bandai
# skeleton's thigh and shin at rest differ by under 10).
MAPPING_HEAD_ANGLE: float = 20.0
# Ours: above the head's first joint, a joint turns on its own (takes a deeper
# clip joint of the neck and head) only when it stands on a neck: a joint of at
# most this share of the surface it carries. The demo robot's neck is an eighth
# of its head; the pieces of the flying cyberpunk robot's stack are within 1.25
# times each other, the KayKit Barbarian's hat 1.4 times its head: those ride on
# what they stand on (usdrig.motion.mapping).
MAPPING_NECK_SHARE: float = 0.5
# Ours: a rig leaf whose parts' centroid is within this fraction of their radius
# of gyration from its pivot turns in place, and the joint limits hold it to its
# parent when a clip limb joint drives it (usdrig.motion.trees.spinning_leaves).
# Over the limb chain ends of the 17 shared characters walking, the cyberpunk
# gun robot's barrels are at 0.02 and the next (Enemy_Large's toes) at 0.22; a
# limb hanging from its end is at 0.5 or more.
MAPPING_SPIN_CENTRE: float = 0.1
# A part whose neighbours (two or more) all touch one host part too, with at
# most this fraction of the host's area, collapses into the host (tufts of hair
# on a head; usdrig.rig.clustering.Criteria.satellite).
SATELLITE_RATIO: float = 0.1

# Joint limits from geometry (usdrig.rig.attachment; retargeting). A joint's turn
# relative to its parent is scaled down until the third of the pairs of
# samples where its parts meet the parent's that open least (quantile 0.35)
# open by at most ATTACHMENT_TOLERANCE of the model's height. At most
# ATTACHMENT_PAIRS pairs per joint; parts farther than ATTACHMENT_REACH of the
# height from their parent's hold nothing. Measured on the seven characters
# with the CMU walk and the Bandai kick (docs/mapping.md): quantile 0.1 left
# Kenney mini's walk at p95 dislocation 7.6 %, 0.2 at 3.6 %, 0.35 at 2.0 %;
# 0.5 held back George's and Leela's limbs further for little gain. Those
# figures are of the meeting-point rule (a pair opens as its two points drift
# apart). The default rule opens a pair only as its child point lifts off the
# parent's surface; with it, quantile 0.6 and 0.85 (14 runs of 7 characters,
# walk and kick) changed rigeval's dislocation little (6 and 8 runs within
# the targets against 6) and held limbs back from the clip (the angle target
# lost on 2 and 4 of 6), so 0.35 stays for both rules.
ATTACHMENT_TOLERANCE: float = 0.01
ATTACHMENT_QUANTILE: float = 0.35
ATTACHMENT_PAIRS: int = 24
ATTACHMENT_REACH: float = 0.1
