# SPDX-License-Identifier: MIT
"""numpy references of kernels/*.cl (the same maths as host/ref/neural_ref.cpp)."""
import numpy as np


def dense_forward(x, w, b, relu):
    y = x @ w + b
    return np.maximum(y, 0) if relu else y


def encoder_summary_compact(t_rows, bins):
    """Histogram fractions of each row's coordinates t in [0, 1] (zeros for an empty row)."""
    out = np.zeros((len(t_rows), bins))
    for r, t in enumerate(t_rows):
        if len(t):
            k = np.clip(np.floor(np.asarray(t) * bins).astype(int), 0, bins - 1)
            np.add.at(out[r], k, 1.0)
            out[r] /= len(t)
    return out


def context_inputs(box, tight, axis):
    """EncoderConfig::context: empty space below / above the tight bounds along the axis (fractions of the box
    extent), the other two box extents relative to this one (log2 clamped to [-8, 8], / 8), smaller first."""
    ext = box[3 + axis] - box[axis]
    rel = [np.clip(np.log2((box[3 + b] - box[b] + 1e-9) / (ext + 1e-9)), -8, 8) / 8 for b in ((axis + 1) % 3, (axis + 2) % 3)]
    return np.array([(tight[axis] - box[axis]) / ext, (box[3 + axis] - tight[3 + axis]) / ext, min(rel), max(rel)])


def adam_step(p, g, m, v, t, lr, grad_scale=1.0, beta1=0.9, beta2=0.999, eps=1e-7):
    g = g * grad_scale
    m = beta1 * m + (1 - beta1) * g
    v = beta2 * v + (1 - beta2) * g * g
    p = p - lr * (m / (1 - beta1 ** t)) / (np.sqrt(v / (1 - beta2 ** t)) + eps)
    return p, m, v


def knn_brute_force(points, queries, k):
    """(indices, squared distances) ordered by (distance, index), float32 distances as nkd computes them."""
    p = points.astype(np.float32)
    out_i = np.zeros((len(queries), k), dtype=np.int64)
    out_d = np.zeros((len(queries), k), dtype=np.float32)
    for i, q in enumerate(queries.astype(np.float32)):
        d = p - q
        d2 = (d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]) + d[:, 2] * d[:, 2]
        order = np.lexsort((np.arange(len(p)), d2))[:k]
        out_i[i], out_d[i] = order, d2[order]
    return out_i, out_d


def ray_triangle_brute_force(vertices, triangles, rays):
    """Closest hit of every ray (float32 (N, 6): origin, direction) against every triangle, in
    float64 (Moeller-Trumbore): (distance, inf on a miss; triangle index, -1 on a miss)."""
    v = vertices.astype(np.float64)
    a, b, c = v[triangles[:, 0]], v[triangles[:, 1]], v[triangles[:, 2]]
    e1, e2 = b - a, c - a
    dist = np.full(len(rays), np.inf)
    tri = np.full(len(rays), -1, dtype=np.int64)
    for i, r in enumerate(rays.astype(np.float64)):
        o, d = r[:3], r[3:]
        p = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, p)
        ok = np.abs(det) > 1e-300
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        s = o - a
        u = np.einsum("ij,ij->i", s, p) * inv
        q = np.cross(s, e1)
        w = (q @ d) * inv
        t = np.einsum("ij,ij->i", e2, q) * inv
        hit = ok & (u >= 0) & (w >= 0) & (u + w <= 1) & (t > 0)
        if hit.any():
            t = np.where(hit, t, np.inf)
            k = int(np.argmin(t))
            dist[i], tri[i] = t[k], k
    return dist, tri
