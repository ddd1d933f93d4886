# SPDX-License-Identifier: MIT
"""nkd's kernels (kernels/*.cl) through pyopencl, unchanged: single kernels against the numpy
references (Kernels), and the neural inference forward (infer_top), the design card's pyopencl
binding, which gives the C++ path's top tree bit for bit on the same device.

The sources are the ones compiled into the library (nkd._nkd.program_source: the embedded copy,
includes inlined), or $NKD_KERNEL_DIR's when it is set, as for the C++ side.
"""
import numpy as np
import pyopencl as cl

from . import _nkd


def program_source(name):
    """The text kernels/NAME is built from, as the C++ library builds it."""
    return _nkd.program_source(name)


class Kernels:
    def __init__(self, ctx=None, fp64=False):
        self.ctx = ctx or cl.create_some_context(interactive=False)
        self.queue = cl.CommandQueue(self.ctx)
        self.fp64 = fp64
        self.real = np.float64 if fp64 else np.float32
        self._programs = {}

    def program(self, name):
        if name not in self._programs:
            opts = ["-cl-std=CL1.2"] + (["-DNKD_REAL_DOUBLE"] if self.fp64 else [])
            self._programs[name] = cl.Program(self.ctx, program_source(name)).build(options=opts)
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

    def adam_step(self, p, g, m, v, t, lr, grad_scale=1.0, beta1=0.9, beta2=0.999, eps=1e-7):
        r = self.real
        bp, bm, bv = self._buf(p), self._buf(m), self._buf(v)
        k = cl.Kernel(self.program("adam.cl"), "adam_step")
        k(self.queue, (len(p),), None, r(lr), r(beta1), r(beta2), r(eps), r(1 - beta1 ** t), r(1 - beta2 ** t),
          r(grad_scale), self._buf(g), bm, bv, bp)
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


# ---------------------------------------------------------------------------------------------
# The inference forward of NeuralCl (host/src/neural/neural_cl.cpp forward_impl, training off) and
# the top tree it gives (host/src/neural/model.cpp infer_top_tree), for one cloud, in float32.
# Level k of the 6-way expanded tree holds 6^k nodes; node n's split on axis a has children
# 6n + 2a (left) and 6n + 2a + 1 (right).

_F = np.float32
_LEAF = 3


def _encoder_layers(enc):
    """(in, out, relu, per_point, w offset, b offset) per layer, as encoder_layers (shapes.h)."""
    layers, at = [], 0
    width = 1
    if enc.get("arch", "compact") == "paper":
        widths = [(w, True, True) for w in enc.get("point_widths", [])]
    else:
        widths = []
        width = enc.get("hist_bins", 32) + (4 if enc.get("context", False) else 0)
    widths += [(w, True, False) for w in enc.get("hidden", [32, 32])] + [(1, False, False)]
    for w, relu, per_point in widths:
        layers.append((width, w, relu, per_point, at, at + width * w))
        at += width * w + w
        width = w
    return layers


class Inference:
    """The neural inference forward of one model on a pyopencl context and queue (the same
    kernels, launches and work-group sizes as the C++ path: one work-item a group on a CPU
    device, the runtime's choice elsewhere). Programs are built once per Inference."""

    def __init__(self, model, ctx=None, queue=None):
        if queue is not None and ctx is None:
            ctx = queue.context
        self.ctx = ctx or cl.create_some_context(interactive=False)
        self.queue = queue or cl.CommandQueue(self.ctx)
        self.model = model
        cfg = model.config
        self.cfg = cfg
        self.enc = cfg["encoder"]
        self.depth = int(cfg["depth"])
        self.layers = _encoder_layers(self.enc)
        dev = self.queue.device
        self.local = (1,) if dev.type & cl.device_type.CPU else None
        self.programs = {f: cl.Program(self.ctx, program_source(f)).build(options=["-cl-std=CL1.2"])
                         for f in ("encoder_forward.cl", "tree_forward.cl")}
        self._kernels = {}
        mf = cl.mem_flags
        self.w, self.b = [], []
        for k, p in enumerate(model.params):
            p = np.asarray(p)
            if len(p) != self.layers[-1][5] + 1:
                raise ValueError(f"{model.path}: level {k} has {len(p)} parameters, the encoder needs {self.layers[-1][5] + 1}")
            ws, bs = [], []
            for (i, o, _, _, wo, bo) in self.layers:
                ws.append(cl.Buffer(self.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=p[wo:wo + i * o].astype(_F)))
                bs.append(cl.Buffer(self.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=p[bo:bo + o].astype(_F)))
            self.w.append(ws)
            self.b.append(bs)

    def _k(self, prog, name):
        if name not in self._kernels:
            self._kernels[name] = cl.Kernel(self.programs[prog], name)
        return self._kernels[name]

    def _run(self, prog, name, global_size, *args):
        if global_size:
            self._k(prog, name)(self.queue, (int(global_size),), self.local, *args)

    def _alloc(self, n, dtype=_F):
        return cl.Buffer(self.ctx, cl.mem_flags.READ_WRITE, max(int(n) * np.dtype(dtype).itemsize, 4))

    def _upload(self, a, dtype):
        a = np.ascontiguousarray(a, dtype=dtype)
        return cl.Buffer(self.ctx, cl.mem_flags.READ_WRITE | cl.mem_flags.COPY_HOST_PTR, hostbuf=a)

    def _read(self, buf, n, dtype=_F):
        out = np.empty(int(n), dtype)
        cl.enqueue_copy(self.queue, out, buf)
        return out

    def forward(self, cloud, root):
        """Runs the forward over `cloud` (M, 3) root space, root box (6,); returns per level
        (box, count, split, option_cost) as float32/uint32 arrays, and the root's normalised cost."""
        u32, cfg = np.uint32, self.cfg
        M, d = len(cloud), self.depth
        points = self._upload(cloud, _F)
        lv = []
        for k in range(d + 1):
            N, S = 6 ** k, M * 3 ** k
            L = {"N": N, "S": S, "box": self._alloc(N * 6), "count": self._alloc(N, np.uint32),
                 "first": self._alloc(N, np.uint32), "list": self._alloc(S, np.uint32), "cost": self._alloc(N)}
            L["tight"] = self._alloc(N * 6)  # the last level's too: the expansion leaf term reads it
            if k < d:
                for name in ("lambda_local", "lambda_in", "lambda", "split"):
                    L[name] = self._alloc(N * 3)
                L["clamped"] = self._alloc(N * 3, np.uint8)
                L["option_cost"], L["weight"] = self._alloc(N * 4), self._alloc(N * 4)
                L["surface"] = self._alloc(N * 12)  # read only with surface weights (surface_radius > 0)
            lv.append(L)
        cl.enqueue_copy(self.queue, lv[0]["box"], np.asarray(root, _F))
        cl.enqueue_copy(self.queue, lv[0]["count"], np.array([M], np.uint32))
        cl.enqueue_copy(self.queue, lv[0]["first"], np.array([0], np.uint32))
        cl.enqueue_copy(self.queue, lv[0]["list"], np.arange(M, dtype=np.uint32))
        term = cfg.get("leaf_term", {})
        expansion = term.get("kind", "linear") == "expansion"
        surface_radius = float(cfg.get("surface_radius", 0.0))
        hist, width = int(self.enc.get("hist_bins", 32)), self.layers[0][0]
        paper = self.enc.get("arch", "compact") == "paper"
        for k in range(d):
            L, C = lv[k], lv[k + 1]
            N, S, rows = L["N"], L["S"], L["N"] * 3
            self._run("tree_forward.cl", "node_tight_bounds", N, u32(N), u32(M), u32(S), points, L["list"], L["first"],
                      L["count"], L["tight"])
            li = 0
            if paper:
                x = self._alloc(3 * S)
                self._run("encoder_forward.cl", "encoder_point_input", rows, u32(N), u32(M), u32(S), points, L["list"],
                          L["first"], L["count"], L["tight"], x)
                while li < len(self.layers) and self.layers[li][3]:
                    x = self._dense(k, li, x, 3 * S)
                    li += 1
                cw = self.layers[li - 1][1] if li else 1
                pooled = self._alloc(rows * cw)
                self._run("encoder_forward.cl", "mean_pool_forward", rows * cw, u32(N), u32(S), u32(cw), L["first"],
                          L["count"], x, pooled)
                x = pooled
            else:
                x = self._alloc(rows * width)
                self._run("encoder_forward.cl", "encoder_summary_compact", rows, u32(N), u32(M), u32(S), u32(hist),
                          u32(width), points, L["list"], L["first"], L["count"], L["box"], L["tight"], x)
            while li < len(self.layers):
                x = self._dense(k, li, x, rows)
                li += 1
            self._run("encoder_forward.cl", "encoder_output_forward", rows, x, L["lambda_local"])
            self._run("tree_forward.cl", "split_forward", rows, u32(0), L["box"], L["tight"], L["count"],
                      L["lambda_local"], L["lambda_in"], L["split"], L["lambda"], L["clamped"])
            if surface_radius > 0:  # the surface weights (docs/EQUATIONS.md)
                self._run("tree_forward.cl", "surface_weight_forward", rows, u32(N), u32(M), u32(S),
                          _F(surface_radius), _F(cfg.get("count_eps", 1e-3)), points, L["list"], L["first"],
                          L["count"], L["split"], L["surface"])
            if k + 1 < d or expansion:  # the expansion leaf term needs the last level's lists
                self._run("tree_forward.cl", "propagate_forward", rows, u32(N), u32(M), u32(S), points, L["list"],
                          L["first"], L["count"], L["box"], L["split"], C["box"], C["first"], C["count"], C["list"])
            else:
                self._run("tree_forward.cl", "propagate_count_forward", rows, u32(N), u32(M), u32(S), points, L["list"],
                          L["first"], L["count"], L["box"], L["split"], C["box"], C["first"], C["count"])
        cost = cfg["cost"]
        ci, ct = _F(cfg.get("ci", 1.0)), _F(cfg.get("ct", 1.2))
        radius = _F(cfg.get("radius", 1e-4))
        if expansion:  # kernels/nkd_common.clh leaf_term: the model's fit and primitives per sample
            self._run("tree_forward.cl", "node_tight_bounds", lv[d]["N"], u32(lv[d]["N"]), u32(M), u32(lv[d]["S"]),
                      points, lv[d]["list"], lv[d]["first"], lv[d]["count"], lv[d]["tight"])
            params = [term["a"]] + list(term["b"]) + [term["scale"]]
        else:
            params = [0.0] * 7
        # NKD_LEAF_TERM_* (nkd_constants.h): the expansion term's measure follows the cost (SAH: area)
        term_code = (2 if cost == "sah" else 1) if expansion else 0
        self._run("tree_forward.cl", "leaf_cost_forward", lv[d]["N"], np.int32(term_code), ct, ci, radius,
                  *[_F(v) for v in params], lv[d]["count"], lv[d]["box"], lv[d]["tight"], lv[d]["cost"])
        kind = np.int32(2 if surface_radius > 0 else 0 if cost == "sah" else 1)  # NKD_COST_* (nkd_constants.h)
        for k in range(d - 1, -1, -1):
            L, C = lv[k], lv[k + 1]
            self._run("tree_forward.cl", "tree_cost_forward", L["N"], u32(L["N"]), kind, _F(cfg.get("radius", 1e-4)),
                      ct, ci, u32(1 if cfg.get("leaf_option", False) else 0), _F(cfg.get("softmin_t", 1.0)), L["count"],
                      L["box"], C["box"], C["cost"], L["surface"], L["option_cost"], L["weight"], L["cost"])
        out = []
        for k in range(d + 1):
            L = lv[k]
            a = {"box": self._read(L["box"], L["N"] * 6).reshape(-1, 6),
                 "count": self._read(L["count"], L["N"], np.uint32)}
            if k < d:
                a["split"] = self._read(L["split"], L["N"] * 3).reshape(-1, 3)
                a["option_cost"] = self._read(L["option_cost"], L["N"] * 4).reshape(-1, 4)
                if surface_radius > 0:
                    a["surface"] = self._read(L["surface"], L["N"] * 12).reshape(-1, 12)
            out.append(a)
        norm = float(ct) if expansion else float(ci) * M  # top_normaliser (nkd/kdtree/cost.h)
        root_cost = float(self._read(lv[0]["cost"], 1)[0]) / norm
        return out, root_cost

    def _dense(self, k, li, x, n):
        i, o, relu, _, _, _ = self.layers[li]
        y = self._alloc(n * o)
        if o % 16 == 0:
            self._run("encoder_forward.cl", "dense_forward_tiled", (n + 3) // 4 * (o // 16), np.uint32(n), np.uint32(i),
                      np.uint32(o), np.uint32(relu), np.uint32(1), x, self.w[k][li], self.b[k][li], y)
        else:
            self._run("encoder_forward.cl", "dense_forward", n * o, np.uint32(i), np.uint32(o), np.uint32(relu), x,
                      self.w[k][li], self.b[k][li], y)
        return y

    def infer_top(self, samples, depth=None, box=None):
        """The top tree over `samples` (M, 3) world space in `box` (default their bounds): recursive
        inference, the option of the minimum cost at each node (first of equals), as
        Model.infer_top(inference="recursive") does on the C++ side."""
        from ._api import Tree, _samples_and_depth
        s, d = _samples_and_depth(samples, depth, self.depth)
        lo = s.min(0) if box is None else np.asarray(box[:3], _F)
        hi = s.max(0) if box is None else np.asarray(box[3:], _F)
        ext = (hi - lo).max()  # RootTransform::fit: origin lo, scale 1 / max extent
        scale = _F(1) / ext if ext > 0 else _F(1)
        cloud = (s - lo) * scale
        root = np.concatenate([(lo - lo) * scale, (hi - lo) * scale]).astype(_F)
        levels, _ = self.forward(cloud, root)
        recursive = d == self.depth
        axis, split, right = [], [], []
        cost = self.cfg["cost"]
        ct, ci = float(self.cfg.get("ct", 1.2)), float(self.cfg.get("ci", 1.0))
        radius = float(self.cfg.get("radius", 1e-4))

        def measure(b):
            e = np.maximum(b[3:].astype(np.float64) - b[:3].astype(np.float64), 0)
            if cost == "sah":
                return 2 * (e[0] * e[1] + e[1] * e[2] + e[2] * e[0])
            return float(np.prod(e + 2 * radius))

        def choose(k, n):
            L = levels[k]
            if k >= d or L["count"][n] == 0:
                return -1
            if recursive:
                return int(np.argmin(L["option_cost"][n].astype(np.float64))) - 1  # first of equals
            C, mp = levels[k + 1], measure(L["box"][n])
            best, ax = np.inf, -1
            for a in range(3):
                cl_, cr = 6 * n + 2 * a, 6 * n + 2 * a + 1
                wl = measure(C["box"][cl_]) / mp if mp > 1e-12 else 1.0
                wr = measure(C["box"][cr]) / mp if mp > 1e-12 else 1.0
                if "surface" in L:  # the surface weights (greedy_axis, nkd/neural/shapes.h)
                    wl, wr = float(L["surface"][n][4 * a]), float(L["surface"][n][4 * a + 1])
                c = ct + ci * (wl * float(C["count"][cl_]) + wr * float(C["count"][cr]))
                if c < best:
                    best, ax = c, a
            if self.cfg.get("leaf_option", False) and ci * float(L["count"][n]) <= best:
                ax = -1
            return ax

        def emit(k, n):  # pre-order, the left child after its parent, as infer_top_tree
            a = choose(k, n)
            me = len(axis)
            axis.append(_LEAF if a < 0 else a)
            split.append(_F(0) if a < 0 else _F(levels[k]["split"][n][a]) / scale + lo[a])
            right.append(0)
            if a >= 0:
                emit(k + 1, 6 * n + 2 * a)
                right[me] = len(axis)
                emit(k + 1, 6 * n + 2 * a + 1)

        emit(0, 0)
        axis = np.array(axis, np.uint32)
        split = np.array(split, _F)
        right = np.array(right, np.uint32)
        # World-space splits can round onto or past a face of their node box: keep them inside
        # (boxes from the unclamped splits, as infer_top_tree's clamp_splits).
        boxes = [None] * len(axis)
        boxes[0] = (lo.astype(_F), hi.astype(_F))
        for n in range(len(axis)):
            if axis[n] != _LEAF:
                a, (blo, bhi) = axis[n], boxes[n]
                lhi, rlo = bhi.copy(), blo.copy()
                lhi[a] = rlo[a] = split[n]
                boxes[n + 1], boxes[right[n]] = (blo, lhi), (rlo, bhi)
        for n in range(len(axis)):
            if axis[n] != _LEAF:
                a = axis[n]
                split[n] = min(max(split[n], boxes[n][0][a]), boxes[n][1][a])
        zeros = np.zeros(len(axis), np.uint32)
        return Tree({"axis": axis, "split": split, "a": np.where(axis == _LEAF, zeros, right), "b": zeros,
                     "prim_indices": np.zeros(0, np.uint32), "bounds": tuple(lo.tolist()) + tuple(hi.tolist())})


def infer_top(model, samples, depth=None, ctx=None, queue=None, box=None):
    """The pyopencl path of Model.infer_top (recursive inference): the same top tree bit for bit
    on the same device. For many calls keep an Inference(model, ctx, queue) instead: it builds
    its programs once."""
    return Inference(model, ctx, queue).infer_top(samples, depth, box)
