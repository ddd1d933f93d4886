# SPDX-License-Identifier: MIT
"""nkd: k-d trees and BVHs whose top levels a small neural network infers, with scipy-style
nearest-neighbour queries and open3d/trimesh-style ray casting.

    import nkd, numpy as np
    pts = np.random.rand(100_000, 3).astype(np.float32)
    tree = nkd.KDTree(pts)                     # the neural hybrid (bundled model)
    d, i = tree.query(pts[:10], k=8)           # as scipy.spatial.cKDTree.query
    mesh = nkd.load_scene("scene.glb")
    scene = nkd.RayScene(mesh.vertices, mesh.triangles)
    hits = scene.cast_rays(rays)               # as open3d's RaycastingScene.cast_rays

Names: Device, KDTree, RayScene, Mesh, Model, Tree, load_scene, load_model, bundled_model_path,
default_device, list_devices; nkd.kernels (needs pyopencl): the neural inference through pyopencl over the same
kernels/*.cl; nkd.files: readers of nkd's files; nkd.reference: numpy references of the kernels.
"""
from . import _nkd
from ._api import (INVALID_ID, MAX_K, Device, KDTree, Mesh, Model, RayScene, Tree, bundled_model_path,  # noqa: F401
                   default_device, list_devices, load_model, load_scene)
from . import files, reference  # noqa: F401

__version__ = _nkd.version()


def __getattr__(name):
    # nkd.kernels imports pyopencl, which the rest of the package does not need.
    if name == "kernels":
        import importlib
        return importlib.import_module(".kernels", __name__)
    raise AttributeError(f"module 'nkd' has no attribute {name!r}")
