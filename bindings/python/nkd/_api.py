# SPDX-License-Identifier: MIT
"""The Python API over nkd._nkd (the C++ facade nkd/nkd.h and nkd/nkd_rt.h).

Conventions (README "Python"):
- Arrays in: anything numpy can read as (N, 3) real numbers (rays (..., 6)); converted to
  C-contiguous float32 once, and the conversion is the only copy made on the Python side.
- Arrays out: numpy. Distances are float32 (nkd computes squared float32 distances summed as
  ((dx*dx + dy*dy) + dz*dz), so ties break by the lower index, the same on every tree).
- Errors: ValueError for bad arrays, options and files, FileNotFoundError for a missing file,
  RuntimeError for OpenCL. Each names the file or argument and the problem.
- workers: -1 every core (NKD_THREADS if set), n > 0 that many threads for that call.
- The GIL is released while nkd builds, queries and traces: Python threads run in parallel.
"""
import json
import math
import os
import threading

import numpy as np

from . import _nkd

INVALID_ID = 0xFFFFFFFF  #: primitive id of a miss, as open3d's RaycastingScene.INVALID_ID
MAX_K = _nkd.MAX_K       #: the largest k a kNN query takes (scipy has no limit; nkd's search keeps k <= 64)
_MODELS = os.path.join(os.path.dirname(__file__), "models")
_BUNDLED = {"nn": "nn_vvh_d5.nkdm", "rt": "rt_sah_d4.nkdm"}


def bundled_model_path(task):
    """Path of the model shipped for task 'nn' (VVH, depth 5) or 'rt' (SAH, depth 4)."""
    if task not in _BUNDLED:
        raise ValueError(f"task must be 'nn' or 'rt', not {task!r}")
    p = os.path.join(_MODELS, _BUNDLED[task])
    return p if os.path.exists(p) else _nkd.bundled_model_path(task)


def _array(a, name, cols, dtype=np.float32, allow_single=False):
    """`a` as a C-contiguous (N, cols) array of `dtype`; a (cols,) vector when allow_single. The
    values (NaN, infinities, beyond +-1e18) are checked by the C++ side, which names the first row."""
    if hasattr(a, "get") and hasattr(a, "queue"):  # a pyopencl.array.Array: read it back
        a = a.get()
    try:
        arr = np.asarray(a)
    except Exception as e:  # ragged lists and the like
        raise ValueError(f"{name}: not an array ({e})") from None
    if arr.dtype.kind not in "fiu":
        raise ValueError(f"{name}: dtype {arr.dtype} is not a real number type (expected float32)")
    single = arr.ndim == 1 and allow_single
    if single:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != cols:
        raise ValueError(f"{name}: shape {np.shape(a)}, expected (N, {cols})" + (f" or ({cols},)" if allow_single else ""))
    if dtype == np.float32 and arr.dtype.kind == "f" and arr.dtype.itemsize > 4 and arr.size:
        # Doubles beyond float32's range would arrive as infinities: name them for what they are.
        lo, hi = arr.min(), arr.max()
        if max(-lo, hi) > _nkd.MAX_COORDINATE:
            raise ValueError(f"{name}: a coordinate of magnitude {max(-lo, hi):.3g} is beyond nkd's range (+-1e18)")
    if dtype == np.uint32:
        if arr.dtype.kind == "f":
            raise ValueError(f"{name}: dtype {arr.dtype}, expected integer vertex indices")
        if arr.size and (arr.min() < 0 or arr.max() > 0xFFFFFFFF):
            raise ValueError(f"{name}: index {int(arr.min() if arr.min() < 0 else arr.max())} outside [0, 2^32)")
    return np.ascontiguousarray(arr, dtype=dtype), single


def _samples_and_depth(samples, depth, model_depth):
    """The top's samples as (M, 3) float32 and its depth (None: the model's), checked."""
    s, _ = _array(samples, "samples", 3)
    if len(s) == 0:
        raise ValueError("samples: no points")
    d = model_depth if depth is None else int(depth)
    if not 1 <= d <= model_depth:
        raise ValueError(f"depth {d} outside [1, {model_depth}] for this model")
    return s, d


def _threads(workers):
    if workers is None or workers == -1:
        return 0
    if not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ValueError(f"workers must be -1 (every core) or a positive integer, not {workers!r}")
    return int(workers)


class Device:
    """An OpenCL device for the neural builder.

    Device() picks NKD_CL_DEVICE, then PYOPENCL_CTX, then the first CPU device; Device(selector=...)
    takes "P:D" or a substring of "platform device". Device(ctx, queue) shares a pyopencl context
    and queue (retained for the Device's life). The OpenCL programs are built once per Device
    (from the on-disk binary cache when warm), so later builds on it pay no program build.
    """

    def __init__(self, ctx=None, queue=None, selector=""):
        if ctx is None and queue is None:
            self._dev = _nkd.Device(selector)
        else:
            if queue is None:
                raise ValueError("Device(ctx, queue): a shared context needs its queue too")
            ctx = ctx if ctx is not None else queue.context
            self._dev = _nkd.Device.from_pointers(int(ctx.int_ptr), int(queue.int_ptr))
        self.ctx, self.queue = ctx, queue
        self.info = self._dev.info()  # creates the context now, so a bad selector fails here

    @property
    def name(self):
        """The OpenCL device's name."""
        return self.info["name"]

    def program_builds(self):
        """(programs loaded from the on-disk cache, programs compiled) by this Device so far."""
        return self._dev.program_builds()

    def __repr__(self):
        return f"nkd.Device({self.info['platform']!r} {self.info['name']!r})"


def list_devices():
    """The OpenCL devices: dicts of selector ("P:D", for Device(selector=...)), platform, name, cpu, fp64."""
    return _nkd.list_devices()


_default_device = None
_default_lock = threading.Lock()


def default_device():
    """The Device every call without device= uses: the library's shared one (nkd::Device::shared()),
    so KDTree, RayScene and Model.infer_top without a device build their programs once between them."""
    global _default_device
    with _default_lock:
        if _default_device is None:
            d = Device.__new__(Device)
            d._dev, d.ctx, d.queue = _nkd.Device.shared(), None, None
            d.info = d._dev.info()
            _default_device = d
        return _default_device


def _device(device):
    if device is None:
        return None  # the C++ side creates its shared device only if a neural top runs
    if not isinstance(device, Device):
        raise ValueError(f"device must be an nkd.Device, not {type(device).__name__}")
    return device._dev


class Mesh:
    """A triangle mesh: vertices (V, 3) float32 and triangles (T, 3) uint32 (what load_scene gives)."""

    def __init__(self, vertices, triangles, info=None):
        self.vertices, _ = _array(vertices, "vertices", 3)
        self.triangles, _ = _array(triangles, "triangles", 3, dtype=np.uint32)
        self.info = info or {}

    def sample(self, n, seed=1):
        """n area-weighted points on the surface, float32 (n, 3): the points `nkd query SCENE
        --points n --seed S` builds over (deterministic in seed)."""
        if int(n) < 1:
            raise ValueError(f"n must be at least 1, not {n!r}")
        return _nkd.sample_surface(self.vertices, self.triangles, int(n), int(seed))

    def __repr__(self):
        return f"nkd.Mesh({len(self.vertices)} vertices, {len(self.triangles)} triangles)"


def load_scene(path):
    """A glTF 2.0 scene (.glb or .gltf) flattened to one Mesh in world space (nodes, instancing).

    Zero-area triangles are dropped (counted in .info); a missing file raises FileNotFoundError,
    a malformed one ValueError naming the file and the problem.
    """
    v, t, info = _nkd.load_scene(os.fspath(path))
    return Mesh(v, t, info)


class Tree:
    """A k-d tree's nodes as arrays (the shared layout, docs/FORMATS.md): axis (3 = leaf), split,
    a, b (inner: a is the right child, the left child follows its parent; leaf: a is the first
    index into prim_indices, b the count) and bounds (lo x y z, hi x y z)."""

    def __init__(self, arrays):
        self.axis, self.split = arrays["axis"], arrays["split"]
        self.a, self.b = arrays["a"], arrays["b"]
        self.prim_indices = arrays["prim_indices"]
        self.bounds = tuple(arrays["bounds"])

    @property
    def nodes(self):
        return len(self.axis)

    @property
    def leaves(self):
        return int((self.axis == 3).sum())

    @property
    def depth(self):
        """Levels below the root of the deepest leaf."""
        best, stack = 0, [(0, 0)]
        while stack:
            n, d = stack.pop()
            best = max(best, d)
            if self.axis[n] != 3:
                stack += [(n + 1, d + 1), (int(self.a[n]), d + 1)]
        return best

    def __eq__(self, other):
        """Bit for bit: the same nodes, splits and primitive order."""
        return isinstance(other, Tree) and all(
            np.array_equal(getattr(self, f).view(np.uint32), getattr(other, f).view(np.uint32))
            for f in ("axis", "split", "a", "b", "prim_indices"))

    def __repr__(self):
        return f"nkd.Tree({self.nodes} nodes, {self.leaves} leaves, depth {self.depth})"


class Model:
    """A trained model (.nkdm): per-level encoders for one task (nn: VVH, rt: SAH)."""

    def __init__(self, m):
        self._m = m

    path = property(lambda self: self._m.path, doc="The file it was loaded from.")
    task = property(lambda self: self._m.task, doc="'nn' or 'rt'.")
    depth = property(lambda self: self._m.depth, doc="Levels it was trained for.")
    config = property(lambda self: self._m.config, doc="Its configuration (dict: cost, encoder, depth, ...).")
    params = property(lambda self: self._m.params, doc="Per-level parameters, a list of float64 arrays.")
    metadata = property(lambda self: self._m.metadata, doc="What the trainer recorded (dict).")

    def infer_top(self, samples, depth=None, inference="recursive", device=None, box=None):
        """The top tree the model infers over `samples` ((M, 3): numpy, or a pyopencl.array.Array,
        which is read back first). This is the C++ path (NeuralCl on the Device's context); the
        pyopencl path over the same kernels is nkd.kernels.infer_top, equal to it bit for bit.
        depth None: the model's depth. box: (lo x y z, hi x y z), default the samples' bounds."""
        s, d = _samples_and_depth(samples, depth, self.depth)
        dev = device if device is not None else default_device()
        if not isinstance(dev, Device):
            raise ValueError(f"device must be an nkd.Device, not {type(dev).__name__}")
        b = [] if box is None else [float(x) for x in box]
        if len(b) not in (0, 6):
            raise ValueError("box: expected 6 numbers (lo x y z, hi x y z)")
        return Tree(self._m.infer_top(dev._dev, s, d, inference, b))

    def __repr__(self):
        return f"nkd.Model({self.path!r}, task {self.task}, depth {self.depth})"


def load_model(path):
    """A .nkdm model; a malformed file raises ValueError naming the file and the problem."""
    return Model(_nkd.Model.load(os.fspath(path), ""))


def _model_path(model, task):
    if model is None:
        return bundled_model_path(task)
    if isinstance(model, Model):
        return model.path
    return os.fspath(model)


def _check_points(check, verify):
    """The top check's point count from check= or its old name verify= (-1: the library's default)."""
    if check is not None and verify is not None:
        raise ValueError("check and verify (its old name) given together")
    given = check if check is not None else verify
    if isinstance(given, str):
        if given != "all":
            raise ValueError(f"check: {given!r} is not a point count or 'all'")
        return _nkd.CHECK_EVERY_POINT
    return -1 if given is None else int(given)


class KDTree:
    """An exact nearest-neighbour index over (N, 3) points, scipy.spatial.cKDTree's queries.

    builder: 'neural' (default: the shipped VVH model infers the top, checked against the greedy
    builder, expanded by the greedy builder), 'greedy' | 'binned' | 'oracle' (other top builders,
    same expansion) or 'full' (the greedy builder on every point). model: a path or Model
    (default the bundled one); depth None lets the policy decide; samples, seed: the top's input.
    check: the nn top check's point count (None: 8192 for a neural top the policy keeps; 0: off;
    'all': every point, the best pruning of the top at about 5x the default build's time,
    docs/results/draw_study.md; `verify` is its old name). check_pricing: 'expansion' (default:
    the check's subsample priced as the full set's) or 'sample' (as it stands;
    docs/results/check_density.md). expansion: 'fast' (default), 'exact', 'binned' or 'surface' (the
    surface VVH: a node weighs the share of the points within their median nearest-neighbour
    distance of it, not its volume; for queries drawn like the points).
    """

    def __init__(self, data, builder="neural", model=None, depth=None, samples=2048, seed=1, device=None, *,
                 inference="recursive", expansion="fast", bucket=16, check=None, workers=-1, verify=None,
                 check_pricing="expansion"):
        self.data, _ = _array(data, "data", 3)
        self.n, self.m = len(self.data), 3
        if self.n == 0:
            raise ValueError("data: no points")
        self._t = _nkd.PointTree(self.data, builder, _model_path(model, "nn") if builder == "neural" else "",
                                 -1 if depth is None else int(depth), int(samples), int(seed), inference, expansion,
                                 int(bucket), _check_points(check, verify), str(check_pricing), _threads(workers),
                                 _device(device))
        self._report = None

    @classmethod
    def load(cls, data, path, trust=False):
        """A tree saved by save() over these same points (its fingerprint must match: ValueError
        otherwise; trust=True accepts a file without one that covers every point once)."""
        self = cls.__new__(cls)
        self.data, _ = _array(data, "data", 3)
        self.n, self.m = len(self.data), 3
        self._t = _nkd.PointTree.load(self.data, os.fspath(path), bool(trust))
        self._report = None
        return self

    def save(self, path):
        """Writes the tree (.nkdt, with the points' fingerprint), as `nkd build --out` does."""
        self._t.save(os.fspath(path))

    @property
    def report(self):
        """What the build did and cost: the dict `nkd build --json` prints."""
        if self._report is None:
            self._report = json.loads(self._t.report_json)
        return self._report

    @property
    def tree(self):
        """The k-d tree's nodes (Tree)."""
        return Tree(self._t.tree())

    def __len__(self):
        return self.n

    def query(self, x, k=1, eps=0, p=2, distance_upper_bound=math.inf, workers=-1):
        """The k nearest points of each row of x: (distances, indices) as cKDTree.query gives them.

        k an int, or a sequence of ranks (1-based) as in scipy. Shapes: x (..., 3) -> (..., k);
        k = 1 squeezes the last axis; a single point (3,) drops the batch axis. Missing neighbours
        (fewer than k points, or beyond distance_upper_bound) are inf with index n. Distances are
        float32, indices int64. Only the exact Euclidean search: eps = 0, p = 2.
        """
        if eps != 0 or p != 2:
            raise ValueError("nkd answers exact Euclidean queries only (eps=0, p=2)")
        scalar_k = np.isscalar(k)
        try:
            ranks = list(range(1, int(k) + 1)) if scalar_k else [int(r) for r in k]
            ok = bool(ranks) and (int(k) == k if scalar_k else all(int(a) == a for a in k)) and min(ranks) >= 1
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ValueError(f"k must be a positive integer or a sequence of them, not {k!r}")
        xs = np.asarray(x.get() if hasattr(x, "get") and hasattr(x, "queue") else x)
        lead = xs.shape[:-1] if xs.ndim >= 1 else ()
        q, single = _array(xs.reshape(-1, 3) if xs.ndim > 2 else xs, "x", 3, allow_single=True)
        kmax = max(ranks)
        ks = min(kmax, self.n)
        if ks > MAX_K:
            raise ValueError(f"k = {kmax}: nkd's search takes k <= {MAX_K} (with {self.n} points)")
        d2, ids = self._t.knn(q, ks, _threads(workers))
        d = np.sqrt(d2, out=d2)  # in place: the arrays are this call's own
        idx = ids.astype(np.int64)  # ks <= n: every row is full, no missing neighbour inside it
        if ks < kmax:  # fewer points than k: pad as scipy does
            d = np.hstack([d, np.full((len(q), kmax - ks), np.inf, np.float32)])
            idx = np.hstack([idx, np.full((len(q), kmax - ks), self.n, np.int64)])
        if distance_upper_bound != math.inf:
            far = ~(d < distance_upper_bound)
            d[far], idx[far] = np.inf, self.n
        if not scalar_k:  # the ranks asked for, in their order
            sel = [r - 1 for r in ranks]
            d, idx = d[:, sel], idx[:, sel]
        if scalar_k and k == 1:
            d, idx = d[:, 0], idx[:, 0]
            shape = () if single else lead
        else:
            shape = ((len(ranks),) if single else lead + (len(ranks),))
        return d.reshape(shape), idx.reshape(shape)

    def query_ball_point(self, x, r, p=2.0, eps=0, workers=-1, return_sorted=True, return_length=False):
        """Indices of the points within distance r (closed ball, d <= r) of each row of x.

        As cKDTree.query_ball_point: a list for a single point (3,), else an object array of
        lists; return_length gives the counts instead (int64). Sorted by index unless
        return_sorted=False (then by distance). r is one radius for all rows.
        """
        if eps != 0 or p != 2:
            raise ValueError("nkd answers exact Euclidean queries only (eps=0, p=2)")
        if not np.isscalar(r) or not r >= 0:
            raise ValueError(f"r must be one number >= 0, not {r!r}")
        q, single = _array(x, "x", 3, allow_single=True)
        if return_length:
            c = self._t.radius_count(q, float(r), _threads(workers)).astype(np.int64)
            return int(c[0]) if single else c
        offsets, ids, _ = self._t.radius(q, float(r), _threads(workers))
        out = np.empty(len(q), dtype=object)
        for i in range(len(q)):
            row = ids[offsets[i]:offsets[i + 1]].astype(np.int64)
            out[i] = (np.sort(row) if return_sorted in (True, None) else row).tolist()
        return out[0] if single else out

    def locate(self, x, workers=-1):
        """How many points the leaf holding each row of x holds (int64; points on a split plane
        belong to the right side)."""
        q, single = _array(x, "x", 3, allow_single=True)
        c = self._t.locate(q, _threads(workers)).astype(np.int64)
        return int(c[0]) if single else c

    def __repr__(self):
        return f"nkd.KDTree({self.n} points, builder {self.report.get('builder', 'loaded')})"


class RayScene:
    """A BVH over a triangle mesh and rays cast against it, as open3d's RaycastingScene.

    builder: 'neural' (default: the shipped SAH model infers a top k-d tree, Embree builds each
    leaf's BVH), 'greedy' | 'binned' | 'oracle' (other tops), 'full' (Embree's builder over the
    whole scene into nkd's layout) or 'embree' (Embree's own scene, the reference).
    quality: 'high' (spatial splits) or 'medium'. leaves (the hybrids): 'bvh' (Embree's rtcBuildBVH
    per top cell into nkd's layout, traced by nkd) or 'scene' (an Embree scene per top cell under
    one scene of their instances, about Embree's own build time at 'high', rays about 1.08x
    slower: docs/results/rt_builds.md). split_capacity ('high', leaves 'bvh' or 'full'): the
    spatial splits' budget, extra references x the references of each Embree build, in [0, 4]
    (0.2, Embree's own; 0: no spatial splits).
    Triangle ids are the caller's.
    """

    INVALID_ID = INVALID_ID

    def __init__(self, vertices, triangles, builder="neural", quality="high", device=None, *, leaves="bvh",
                 max_leaf=8, split_capacity=0.2, depth=None, samples=2048, seed=1, model=None, inference="recursive",
                 workers=-1):
        v, _ = _array(vertices, "vertices", 3)
        t, _ = _array(triangles, "triangles", 3, dtype=np.uint32)
        self.vertices, self.triangles = v, t
        self._s = _nkd.RayScene(v, t, builder, quality, leaves, int(max_leaf), float(split_capacity),
                                -1 if depth is None else int(depth),
                                int(samples), int(seed), _model_path(model, "rt") if builder == "neural" else "",
                                inference, _threads(workers), _device(device))
        self._report = None

    @classmethod
    def from_mesh(cls, mesh, **kw):
        return cls(mesh.vertices, mesh.triangles, **kw)

    @property
    def report(self):
        """What the build did and cost (builder, sah_cost, nodes, ms_build, top, neural, ...)."""
        if self._report is None:
            self._report = json.loads(self._s.report_json)
        return self._report

    def _rays(self, rays):
        r = np.asarray(rays.get() if hasattr(rays, "get") and hasattr(rays, "queue") else rays)
        if r.ndim < 1 or r.shape[-1] != 6:
            raise ValueError(f"rays: shape {r.shape}, expected (..., 6) = origin, direction")
        flat, _ = _array(r.reshape(-1, 6), "rays", 6)
        return flat, r.shape[:-1]

    def cast_rays(self, rays, tnear=0.0, tfar=math.inf, workers=-1):
        """Closest hits of rays (..., 6): a dict of t_hit (inf on a miss), primitive_ids (uint32,
        INVALID_ID on a miss), primitive_uvs (..., 2), geometry_ids (0 or INVALID_ID) and
        primitive_normals (unit geometric normals, 0 on a miss)."""
        flat, shape = self._rays(rays)
        t, ids, uv = self._s.intersect(flat, float(tnear), float(tfar), _threads(workers))
        hit = ids != INVALID_ID
        normals = _nkd.triangle_normals(self.vertices, self.triangles, ids)
        return {"t_hit": t.reshape(shape), "primitive_ids": ids.reshape(shape),
                "primitive_uvs": uv.reshape(shape + (2,)),
                "geometry_ids": np.where(hit, 0, INVALID_ID).astype(np.uint32).reshape(shape),
                "primitive_normals": normals.reshape(shape + (3,))}

    def test_occlusions(self, rays, tnear=0.0, tfar=math.inf, workers=-1):
        """Whether anything is hit in (tnear, tfar] along each ray (..., 6): bool (...)."""
        flat, shape = self._rays(rays)
        return self._s.occluded(flat, float(tnear), float(tfar), _threads(workers)).astype(bool).reshape(shape)

    def _od(self, origins, directions):
        o, _ = _array(origins, "ray_origins", 3)
        d, _ = _array(directions, "ray_directions", 3)
        if len(o) != len(d):
            raise ValueError(f"{len(o)} ray origins but {len(d)} directions")
        return np.hstack([o, d])

    def intersects_first(self, ray_origins, ray_directions, workers=-1):
        """As trimesh's ray.intersects_first: the first triangle hit by each ray, -1 on a miss (int64)."""
        _, ids, _ = self._s.intersect(self._od(ray_origins, ray_directions), 0.0, math.inf, _threads(workers))
        out = ids.astype(np.int64)
        out[ids == INVALID_ID] = -1
        return out

    def intersects_any(self, ray_origins, ray_directions, workers=-1):
        """As trimesh's ray.intersects_any: whether each ray hits anything (bool)."""
        return self._s.occluded(self._od(ray_origins, ray_directions), 0.0, math.inf, _threads(workers)).astype(bool)

    def __repr__(self):
        return f"nkd.RayScene({len(self.triangles)} triangles, builder {self.report['builder']})"
