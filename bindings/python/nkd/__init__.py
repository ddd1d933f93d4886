# SPDX-License-Identifier: MIT
"""nkd's Python side: the same kernels/*.cl through pyopencl (nkd.kernels), numpy references of
their maths (nkd.reference), and readers for .nkdt trees, .nkdm models and .npy results (nkd.files)."""
from . import files, reference  # noqa: F401
