# SPDX-License-Identifier: MIT
"""Readers for nkd's files (docs/FORMATS.md) with numpy."""
import json
import struct

import numpy as np

NODE = np.dtype([("split", "<f4"), ("axis", "<u4"), ("a", "<u4"), ("b", "<u4")])


def read_tree(path):
    """(header dict, nodes structured array, prim_indices) of a .nkdt file."""
    data = open(path, "rb").read()
    if data[:4] != b"NKDT":
        raise ValueError(f"{path}: not an nkd tree file")
    version, kind, _ = struct.unpack_from("<III", data, 4)
    if version not in (1, 2):
        raise ValueError(f"{path}: tree file version {version} not supported")
    bounds = struct.unpack_from("<6f", data, 16)
    nodes, indices = struct.unpack_from("<QQ", data, 40)
    head = 56 if version == 1 else 96  # version 2: the fingerprint of the primitives follows
    if len(data) != head + 16 * nodes + 4 * indices:
        raise ValueError(f"{path}: size mismatch")
    header = {"version": version, "kind": kind, "bounds": bounds}
    if version == 2:
        count, = struct.unpack_from("<Q", data, 56)
        lo, hi = struct.unpack_from("<3f", data, 64), struct.unpack_from("<3f", data, 76)
        fhash, = struct.unpack_from("<Q", data, 88)
        header["fingerprint"] = {"count": count, "lo": lo, "hi": hi, "hash": fhash}
    n = np.frombuffer(data, NODE, nodes, head)
    idx = np.frombuffer(data, "<u4", indices, head + 16 * nodes)
    return header, n, idx


def read_model(path):
    """(header dict, parameters [depth, P] float64) of a .nkdm file."""
    data = open(path, "rb").read()
    if data[:4] != b"NKDM":
        raise ValueError(f"{path}: not an nkd model")
    version, length = struct.unpack_from("<II", data, 4)
    header = json.loads(data[12:12 + length])
    params = np.frombuffer(data, "<f8", offset=12 + length)
    depth = header["config"]["depth"]
    return header, params.reshape(depth, -1)


def check_tree(nodes, indices, n_points):
    """Structural checks of a point tree: pre-order, every point in exactly one leaf."""
    seen = np.zeros(n_points, dtype=np.int64)
    for i, nd in enumerate(nodes):
        if nd["axis"] == 3:
            seen[indices[nd["a"]:nd["a"] + nd["b"]]] += 1
        else:
            assert i + 1 < len(nodes) and i < nd["a"] < len(nodes), f"node {i}: bad children"
    assert (seen == 1).all(), "every point in exactly one leaf"


def write_gltf(path, vertices, triangles):
    """A minimal glTF 2.0 file (one mesh, embedded buffer) of float32 vertices and uint32 triangles."""
    import base64
    import json

    v = np.ascontiguousarray(vertices, dtype=np.float32)
    t = np.ascontiguousarray(triangles, dtype=np.uint32)
    blob = t.tobytes() + v.tobytes()
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 1}, "indices": 0}]}],
        "buffers": [{"byteLength": len(blob),
                     "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": t.nbytes},
                        {"buffer": 0, "byteOffset": t.nbytes, "byteLength": v.nbytes}],
        "accessors": [{"bufferView": 0, "componentType": 5125, "count": int(t.size), "type": "SCALAR"},
                      {"bufferView": 1, "componentType": 5126, "count": len(v), "type": "VEC3",
                       "min": v.min(axis=0).tolist(), "max": v.max(axis=0).tolist()}],
    }
    with open(path, "w") as f:
        json.dump(doc, f)
