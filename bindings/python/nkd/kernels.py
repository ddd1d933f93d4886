# SPDX-License-Identifier: MIT
"""The kernels in ../../kernels/*.cl through pyopencl, unchanged (built with -I kernels)."""
import os

import numpy as np
import pyopencl as cl

KERNEL_DIR = os.environ.get("NKD_KERNEL_DIR", os.path.join(os.path.dirname(__file__), "..", "..", "..", "kernels"))


class Kernels:
    def __init__(self, ctx=None, fp64=False):
        self.ctx = ctx or cl.create_some_context(interactive=False)
        self.queue = cl.CommandQueue(self.ctx)
        self.fp64 = fp64
        self.real = np.float64 if fp64 else np.float32
        self._programs = {}

    def program(self, name):
        if name not in self._programs:
            src = open(os.path.join(KERNEL_DIR, name)).read()
            opts = ["-cl-std=CL1.2", "-I", os.path.abspath(KERNEL_DIR)] + (["-DNKD_REAL_DOUBLE"] if self.fp64 else [])
            self._programs[name] = cl.Program(self.ctx, src).build(options=opts)
        return self._programs[name]

    def _buf(self, a, dtype=None):
        a = np.ascontiguousarray(a, dtype=dtype or self.real)
        return cl.Buffer(self.ctx, cl.mem_flags.READ_WRITE | cl.mem_flags.COPY_HOST_PTR, hostbuf=a)

    def _get(self, buf, shape, dtype=None):
        out = np.empty(shape, dtype=dtype or self.real)
        cl.enqueue_copy(self.queue, out, buf)
        return out

    def dense_forward(self, x, w, b, relu):
        rows, i = x.shape
        o = w.shape[1]
        y = cl.Buffer(self.ctx, cl.mem_flags.READ_WRITE, rows * o * np.dtype(self.real).itemsize)
        k = cl.Kernel(self.program("encoder_forward.cl"), "dense_forward")
        k(self.queue, (rows * o,), None, np.uint32(i), np.uint32(o), np.uint32(relu), self._buf(x), self._buf(w),
          self._buf(b), y)
        return self._get(y, (rows, o))

    def dense_forward_tiled(self, x, w, b, relu):
        """The register-tiled dense layer (4 rows x 16 outputs a work-item); the width must be a multiple of 16."""
        rows, i = x.shape
        o = w.shape[1]
        if o % 16:
            raise ValueError(f"dense_forward_tiled: {o} outputs, not a multiple of 16")
        y = cl.Buffer(self.ctx, cl.mem_flags.READ_WRITE, rows * o * np.dtype(self.real).itemsize)
        k = cl.Kernel(self.program("encoder_forward.cl"), "dense_forward_tiled")
        k(self.queue, ((rows + 3) // 4 * (o // 16),), None, np.uint32(rows), np.uint32(i), np.uint32(o), np.uint32(relu),
          np.uint32(1), self._buf(x), self._buf(w), self._buf(b), y)
        return self._get(y, (rows, o))

    def adam_step(self, p, g, m, v, t, lr, beta1=0.9, beta2=0.999, eps=1e-7):
        r = self.real
        bp, bm, bv = self._buf(p), self._buf(m), self._buf(v)
        k = cl.Kernel(self.program("adam.cl"), "adam_step")
        k(self.queue, (len(p),), None, r(lr), r(beta1), r(beta2), r(eps), r(1 - beta1 ** t), r(1 - beta2 ** t),
          self._buf(g), bm, bv, bp)
        return self._get(bp, p.shape), self._get(bm, p.shape), self._get(bv, p.shape)

    def encoder_summary_compact(self, points, bins, box=None):
        """One cloud, one node holding every point: rows for the 3 axes, histogram of the tight-normalised
        coordinates; with a node box (lo x y z, hi x y z) also the 4 context inputs (EncoderConfig::context)."""
        m = len(points)
        lo, hi = points.min(0), points.max(0)
        tight = np.concatenate([lo, hi])[None, :]
        w = bins + (4 if box is not None else 0)
        feats = cl.Buffer(self.ctx, cl.mem_flags.READ_WRITE, 3 * w * np.dtype(self.real).itemsize)
        k = cl.Kernel(self.program("encoder_forward.cl"), "encoder_summary_compact")
        k(self.queue, (3,), None, np.uint32(1), np.uint32(m), np.uint32(m), np.uint32(bins), np.uint32(w), self._buf(points),
          self._buf(np.arange(m), np.uint32), self._buf([0], np.uint32), self._buf([m], np.uint32),
          self._buf(tight if box is None else np.asarray(box)[None, :]), self._buf(tight), feats)
        return self._get(feats, (3, w))
