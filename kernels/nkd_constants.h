/* SPDX-License-Identifier: MIT */
/* Constants shared by the kernels (OpenCL C, through nkd_common.clh) and the host (C++: the OpenCL
   wrapper host/src/neural/neural_cl.cpp and the reference host/ref/neural_ref.cpp, which tie them
   to the enums CostKind (nkd/kdtree/cost.h) and CountGradient (nkd/neural/config.h) with
   static_asserts). Plain #defines, so one file is valid in both languages. */
#ifndef NKD_CONSTANTS_H
#define NKD_CONSTANTS_H

/* The node measure (CostKind): SAH surface area, or VVH volume of the box grown by the radius. */
#define NKD_COST_SAH 0
#define NKD_COST_VVH 1
/* The top's surface weights (NeuralConfig::surface_radius > 0; a kernel argument only, never a
   CostKind): a child's weight is the share of its parent's points within r of the child's box
   along the split axis (surface_weight_forward), the queries taken to be drawn like the points. */
#define NKD_COST_SURFACE 2

/* The replacement gradient of the piecewise-constant child counts (CountGradient, paper §5.3):
   none, the paper's (nearest coordinates on either side of the split), or the marginal one (the
   cost's change as the nearest point crosses the split). */
#define NKD_COUNT_GRADIENT_NONE 0
#define NKD_COUNT_GRADIENT_PAPER 1
#define NKD_COUNT_GRADIENT_MARGINAL 2

/* NeuralConfig::leaf_option: whether an inner node of the top may also end as a leaf. */
#define NKD_LEAF_OPTION_OFF 0
#define NKD_LEAF_OPTION_ON 1

/* LeafTermKind (nkd/kdtree/leaf_term.h): a top leaf priced ci N (Eq. 4), or at its expansion's cost. */
#define NKD_LEAF_TERM_LINEAR 0
#define NKD_LEAF_TERM_EXPANSION 1
#define NKD_LEAF_TERM_EXPANSION_AREA 2 /* the SAH term: P the surface area (LeafTerm::area) */

/* The one safe-division epsilon: extents and measures below it are treated as zero. */
#define NKD_SAFE_EPS_VALUE 1e-12

#endif
