# SPDX-License-Identifier: MIT
"""The installed nkd package as a Python user meets it: KDTree against scipy's cKDTree and numpy
brute force, RayScene against embreex, Model.infer_top through both paths, threads, bad input,
save/load and the CLI's tree file."""
import json
import os
import subprocess
import threading

import numpy as np
import pytest

import nkd

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
BIN = os.environ.get("NKD_BIN", os.path.join(ROOT, "build", "bin"))
SCENE = os.path.join(ROOT, "data", "koala_scan.glb")
BUILDERS = ["neural", "greedy", "binned", "oracle", "full"]


def f32_d2(points, q, ids):
    """Squared float32 distances in nkd's order ((dx*dx + dy*dy) + dz*dz)."""
    d = points[ids] - q[:, None, :]
    return (d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]) + d[..., 2] * d[..., 2]


def brute_knn(points, q, k):
    """Exact float32 kNN, ties by the lower index (nkd's answer)."""
    d = points[None, :, :] - q[:, None, :]
    d2 = (d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]) + d[..., 2] * d[..., 2]
    kth = np.partition(d2, k - 1, axis=1)[:, k - 1]  # the k-th distance: every tie with it stays in play
    order = np.empty((len(q), k), np.int64)
    for r in range(len(q)):
        ids = np.flatnonzero(d2[r] <= kth[r])
        order[r] = ids[np.lexsort((ids, d2[r, ids]))][:k]
    return np.take_along_axis(d2, order, 1), order


@pytest.fixture(scope="module")
def cloud():
    rng = np.random.default_rng(11)
    # A surface-like set (thin slab) with duplicated points and a grid, so ties happen.
    pts = rng.random((30000, 3)).astype(np.float32) * np.float32([4, 2, 0.05])
    pts[:500] = np.round(pts[:500] * 8) / 8
    pts[500:600] = pts[:100]
    qs = np.vstack([rng.random((1500, 3)).astype(np.float32) * np.float32([4, 2, 0.05]), pts[:50]])
    return pts, qs


@pytest.fixture(scope="module")
def brute64(cloud):
    """The exact 64 nearest of every query (the first k of them are the exact k nearest)."""
    pts, qs = cloud
    parts = [brute_knn(pts, qs[i:i + 100], 64) for i in range(0, len(qs), 100)]
    return np.vstack([p[0] for p in parts]), np.vstack([p[1] for p in parts])


@pytest.fixture(scope="module")
def trees(cloud):
    pts, _ = cloud
    # depth=5 forces the model on so few points (the policy would take the greedy top).
    return {b: nkd.KDTree(pts, builder=b, depth=(5 if b == "neural" else (3 if b == "oracle" else None)))
            for b in BUILDERS}


def test_the_installed_package_is_tested():
    assert "site-packages" in nkd.__file__ or os.environ.get("NKD_TEST_SOURCE_TREE") == "1", nkd.__file__
    assert nkd.__version__ == "0.1.0"
    assert os.path.exists(nkd.bundled_model_path("nn")) and os.path.exists(nkd.bundled_model_path("rt"))


def test_neural_tree_used_the_model(trees):
    r = trees["neural"].report
    assert r["neural"]["used"] and r["neural"]["depth"] == 5
    assert r["final"]["nodes"] == trees["neural"].tree.nodes
    assert trees["greedy"].report["builder"] == "greedy"


@pytest.mark.parametrize("builder", BUILDERS)
@pytest.mark.parametrize("k", [1, 8, 64])
def test_knn_equals_brute_force_and_scipy(cloud, trees, brute64, builder, k):
    cKDTree = pytest.importorskip("scipy.spatial").cKDTree
    pts, qs = cloud
    d, i = trees[builder].query(qs, k=k)
    if k == 1:
        assert d.shape == (len(qs),) and i.shape == (len(qs),)
        d, i = d[:, None], i[:, None]
    assert d.dtype == np.float32 and i.dtype == np.int64
    bd2, bi = brute64[0][:, :k], brute64[1][:, :k]
    np.testing.assert_array_equal(i, bi)  # exact, ties by index
    np.testing.assert_array_equal(d * d, np.sqrt(bd2) * np.sqrt(bd2))
    sd, si = cKDTree(pts).query(qs, k=k)
    sd, si = sd.reshape(len(qs), k), si.reshape(len(qs), k)
    np.testing.assert_allclose(d, sd, rtol=1e-5, atol=1e-7)
    # Where the indices differ, the float32 distances are equal (a tie) or within float32 rounding.
    diff = i != si
    ours, theirs = f32_d2(pts, qs, i)[diff], f32_d2(pts, qs, si)[diff]
    assert np.all(np.abs(ours - theirs) <= 1e-6 * np.maximum(ours, 1e-30) + 1e-12), (ours, theirs)


def test_knn_shapes_and_missing_neighbours_follow_scipy(cloud):
    cKDTree = pytest.importorskip("scipy.spatial").cKDTree
    pts, qs = cloud
    small = pts[:5]
    t, s = nkd.KDTree(small, builder="greedy"), cKDTree(small)
    d, i = t.query(qs[:7], k=9)  # k > n: padded with inf and n
    sd, si = s.query(qs[:7], k=9)
    assert d.shape == (7, 9) and np.all(np.isinf(d[:, 5:])) and np.all(i[:, 5:] == 5)
    np.testing.assert_array_equal(i, si)
    d1, i1 = t.query(qs[0])  # one point, k = 1: scalars
    assert np.ndim(d1) == 0 and np.ndim(i1) == 0 and i1 == s.query(qs[0])[1]
    d2, i2 = t.query(qs[0], k=3)
    assert d2.shape == (3,)
    d3, i3 = t.query(qs[:4].reshape(2, 2, 3), k=2)  # leading axes kept
    assert d3.shape == (2, 2, 2)
    dk, ik = t.query(qs[:4], k=[1, 3])
    np.testing.assert_array_equal(ik, s.query(qs[:4], k=[1, 3])[1])
    one = nkd.KDTree(pts[:1], builder="greedy")  # a single point
    assert one.query(qs[:3])[1].tolist() == [0, 0, 0]


def test_distance_upper_bound(cloud, trees):
    cKDTree = pytest.importorskip("scipy.spatial").cKDTree
    pts, qs = cloud
    bound = 0.02
    d, i = trees["neural"].query(qs, k=8, distance_upper_bound=bound)
    sd, si = cKDTree(pts).query(qs, k=8, distance_upper_bound=bound)
    far = np.isinf(sd)
    near_bound = np.abs(np.nan_to_num(sd, posinf=0) - bound) < 1e-6
    ok = ~near_bound
    np.testing.assert_array_equal(np.isinf(d)[ok], far[ok])
    assert np.all(i[np.isinf(d)] == len(pts))
    assert np.all(d[~np.isinf(d)] < bound)


@pytest.mark.parametrize("builder", ["neural", "full"])
def test_radius_equals_scipy(cloud, trees, builder):
    cKDTree = pytest.importorskip("scipy.spatial").cKDTree
    pts, qs = cloud
    r = 0.03
    got = trees[builder].query_ball_point(qs, r)
    want = cKDTree(pts).query_ball_point(qs, r)
    counts = trees[builder].query_ball_point(qs, r, return_length=True)
    for g, w, c, q in zip(got, want, counts, qs):
        if g != sorted(w):
            # Only points at the boundary, where float32 and float64 disagree, may differ.
            for j in set(g) ^ set(w):
                assert abs(float(np.linalg.norm(pts[j].astype(np.float64) - q)) - r) < 1e-6
        assert c == len(g)
    single = trees[builder].query_ball_point(qs[0], r)
    assert isinstance(single, list) and single == sorted(single)


def test_locate_gives_leaf_populations(trees, cloud):
    pts, qs = cloud
    pop = trees["full"].locate(qs)
    assert pop.shape == (len(qs),) and pop.min() >= 1 and pop.max() <= 16


def test_four_python_threads_share_one_tree(cloud, trees):
    pts, qs = cloud
    t = trees["neural"]
    want = t.query(qs, k=8)[1]
    results, errors = [None] * 4, []

    def work(n):
        try:
            for _ in range(3):
                results[n] = t.query(qs, k=8, workers=1 + n % 2)[1]
        except Exception as e:  # pragma: no cover
            errors.append(e)

    threads = [threading.Thread(target=work, args=(n,)) for n in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert not errors
    for r in results:
        np.testing.assert_array_equal(r, want)


def test_builds_from_two_threads_on_one_device(cloud):
    pts, _ = cloud
    dev = nkd.Device()
    out = [None, None]

    def work(n):
        out[n] = nkd.KDTree(pts, depth=5, device=dev).tree

    ths = [threading.Thread(target=work, args=(n,)) for n in range(2)]
    [t.start() for t in ths]
    [t.join() for t in ths]
    assert out[0] == out[1]


def test_second_build_on_a_device_pays_no_program_build(cloud):
    pts, _ = cloud
    dev = nkd.Device()
    nkd.KDTree(pts, depth=5, device=dev)
    before = dev.program_builds()
    r = nkd.KDTree(pts, depth=5, device=dev).report
    assert dev.program_builds() == before
    assert r["neural"]["ms_program_build"] < 1.0
    # Without device=: KDTree and Model.infer_top share the library's default Device.
    nkd.KDTree(pts, depth=5)
    shared = nkd.default_device().program_builds()
    nkd.load_model(nkd.bundled_model_path("nn")).infer_top(pts[:2048])
    assert nkd.KDTree(pts, depth=5).report["neural"]["ms_program_build"] < 1.0
    assert nkd.default_device().program_builds() == shared


def test_save_load_round_trip_and_refusal(tmp_path, cloud, trees):
    pts, qs = cloud
    p = tmp_path / "t.nkdt"
    trees["neural"].save(p)
    back = nkd.KDTree.load(pts, p)
    assert back.tree == trees["neural"].tree
    np.testing.assert_array_equal(back.query(qs, k=4)[1], trees["neural"].query(qs, k=4)[1])
    other = pts.copy()
    other[[0, 1]] = other[[1, 0]]  # the same points in another order
    with pytest.raises(ValueError, match="t.nkdt"):
        nkd.KDTree.load(other, p)


def test_saved_file_equals_the_cli_file(tmp_path, cloud):
    nkd_bin = os.path.join(BIN, "nkd")
    if not os.path.exists(nkd_bin):
        pytest.skip(f"{nkd_bin} not built")
    pts, _ = cloud
    np.save(tmp_path / "p.npy", pts)
    for builder, extra in [("neural", ["--depth", "5"]), ("greedy", [])]:
        subprocess.run([nkd_bin, "build", "--task", "nn", "--points-file", str(tmp_path / "p.npy"), "--builder", builder,
                        "--seed", "7", "--out", str(tmp_path / f"cli_{builder}.nkdt"), "--json"] + extra,
                       check=True, capture_output=True)
        nkd.KDTree(pts, builder=builder, seed=7, depth=5 if builder == "neural" else None).save(tmp_path / f"py_{builder}.nkdt")
        assert (tmp_path / f"cli_{builder}.nkdt").read_bytes() == (tmp_path / f"py_{builder}.nkdt").read_bytes()


def test_same_seed_same_tree_bit_for_bit(cloud):
    pts, _ = cloud
    a, b = nkd.KDTree(pts, depth=5, seed=3).tree, nkd.KDTree(pts, depth=5, seed=3).tree
    assert a == b


def test_check_pricing_reaches_the_build_and_keeps_the_answers(cloud, brute64):
    pts, qs = cloud
    t = nkd.KDTree(pts, depth=5, check=4096, check_pricing="sample")
    assert t.report["check"]["pricing"] == "sample"
    assert nkd.KDTree(pts, depth=5, check=4096).report["check"]["pricing"] == "expansion"
    _, i = t.query(qs, k=1)
    assert np.array_equal(i, brute64[1][:, 0])
    with pytest.raises(ValueError, match="sample or expansion"):
        nkd.KDTree(pts, depth=5, check_pricing="dense")


def test_check_all_checks_on_every_point(cloud, brute64):
    pts, qs = cloud
    t = nkd.KDTree(pts, depth=5, check="all")
    assert t.report["check"]["points"] == len(pts)
    _, i = t.query(qs, k=1)
    assert np.array_equal(i, brute64[1][:, 0])
    with pytest.raises(ValueError, match="point count or 'all'"):
        nkd.KDTree(pts, depth=5, check="most")


# ---------------------------------------------------------------------------------------------
# Bad input: an exception that names the problem, never a crash.

@pytest.mark.parametrize("data,match", [
    (np.zeros((10, 2), np.float32), r"shape"),
    (np.zeros((0, 3), np.float32), r"no points"),
    (np.array([["a", "b", "c"]]), r"dtype"),
    (np.array([[0, 0, np.nan]] * 3, np.float32), r"NaN"),
    (np.array([[0, 0, 1e30]] * 3), r"range"),
])
def test_bad_points_raise_value_error(data, match):
    with pytest.raises(ValueError, match=match):
        nkd.KDTree(data, builder="greedy")


def test_bad_queries_and_options_raise(trees, cloud):
    t = trees["greedy"]
    pts, qs = cloud
    with pytest.raises(ValueError, match="x"):
        t.query(np.zeros((4, 4), np.float32))
    with pytest.raises(ValueError, match="NaN"):
        t.query(np.array([[np.nan, 0, 0]], np.float32))
    with pytest.raises(ValueError, match="k"):
        t.query(qs, k=0)
    with pytest.raises(ValueError, match="k <= 64"):
        t.query(qs, k=65)
    with pytest.raises(ValueError, match="eps"):
        t.query(qs, eps=0.1)
    with pytest.raises(ValueError, match="workers"):
        t.query(qs, workers=0)
    with pytest.raises(ValueError, match="builder"):
        nkd.KDTree(pts, builder="fastest")
    with pytest.raises(ValueError, match="r must be"):
        t.query_ball_point(qs, -1.0)


def test_bad_files_raise_with_the_file_name(tmp_path, cloud):
    pts, _ = cloud
    with pytest.raises(FileNotFoundError, match="nope.glb"):
        nkd.load_scene(tmp_path / "nope.glb")
    with pytest.raises(FileNotFoundError, match="nope.nkdm"):
        nkd.load_model(tmp_path / "nope.nkdm")
    bad = tmp_path / "bad.nkdm"
    bad.write_bytes(b"NKDM\x01\x00\x00\x00garbage")
    with pytest.raises(ValueError, match="bad.nkdm"):
        nkd.load_model(bad)
    with pytest.raises(ValueError, match="bad.nkdm"):
        nkd.KDTree(pts, model=bad, depth=5)
    glb = tmp_path / "bad.glb"
    glb.write_bytes(b"glTF\x02\x00\x00\x00\x10\x00\x00\x00")
    with pytest.raises(ValueError, match="bad.glb"):
        nkd.load_scene(glb)
    with pytest.raises(FileNotFoundError, match="none.nkdt"):
        nkd.KDTree.load(pts, tmp_path / "none.nkdt")
    with pytest.raises(ValueError, match="model is for task rt"):
        nkd.KDTree(pts, model=nkd.bundled_model_path("rt"), depth=5)


def test_bad_device_selector_raises():
    with pytest.raises(ValueError, match="no device matches"):
        nkd.Device(selector="no-such-device-anywhere")


# ---------------------------------------------------------------------------------------------
# Models and the two inference paths.

def test_model_properties():
    m = nkd.load_model(nkd.bundled_model_path("nn"))
    assert m.task == "nn" and m.depth == 5 and m.config["cost"] == "vvh"
    assert len(m.params) == 5 and all(p.dtype == np.float64 for p in m.params)


def test_infer_top_from_numpy_and_from_a_device_array_through_both_paths():
    cl = pytest.importorskip("pyopencl")
    import pyopencl.array as cla
    from nkd import kernels
    rng = np.random.default_rng(2)
    samples = (rng.random((2048, 3)) * [3, 1, 0.4]).astype(np.float32)
    ctx = cl.create_some_context(interactive=False)
    queue = cl.CommandQueue(ctx)
    dev = nkd.Device(ctx, queue)  # nkd on the user's own context
    for task in ("nn", "rt"):
        m = nkd.load_model(nkd.bundled_model_path(task))
        a = m.infer_top(samples, device=dev)
        b = m.infer_top(cla.to_device(queue, samples), device=dev)
        c = kernels.Inference(m, ctx, queue).infer_top(samples)
        assert a == b == c, task
        assert a.nodes == 2 ** (m.depth + 1) - 1  # complete trees (no leaf option)
        shallow = m.infer_top(samples, depth=3, device=dev)
        assert shallow == kernels.infer_top(m, samples, depth=3, ctx=ctx, queue=queue)
    # A model on the expansion leaf term (its last level's lists, tight bounds and leaf term).
    m = nkd.load_model(os.path.join(ROOT, "models", "ablation", "leaf_term", "exp_d3_s1.nkdm"))
    assert m.config["leaf_term"]["kind"] == "expansion"
    assert m.infer_top(samples, device=dev) == kernels.Inference(m, ctx, queue).infer_top(samples)
    # An rt model on the SAH's area expansion term (NKD_LEAF_TERM_EXPANSION_AREA).
    m = nkd.load_model(os.path.join(ROOT, "models", "ablation", "rt_sah_d4_expansion.nkdm"))
    assert m.config["cost"] == "sah" and m.config["leaf_term"]["kind"] == "expansion"
    assert m.infer_top(samples, device=dev) == kernels.Inference(m, ctx, queue).infer_top(samples)
    # A model on the surface weights (surface_weight_forward; the shallow read-out chooses by them).
    m = nkd.load_model(os.path.join(ROOT, "models", "nn_svh_d5.nkdm"))
    assert m.config["surface_radius"] > 0
    assert m.infer_top(samples, device=dev) == kernels.Inference(m, ctx, queue).infer_top(samples)
    assert m.infer_top(samples, depth=3, device=dev) == kernels.infer_top(m, samples, depth=3, ctx=ctx, queue=queue)


# ---------------------------------------------------------------------------------------------
# Rays against embreex.

@pytest.fixture(scope="module")
def koala():
    if not os.path.exists(SCENE):
        pytest.skip(f"{SCENE} missing")
    return nkd.load_scene(SCENE)


def random_rays(mesh, n, seed):
    rng = np.random.default_rng(seed)
    lo, hi = mesh.vertices.min(0), mesh.vertices.max(0)
    c, r = (lo + hi) / 2, float(np.linalg.norm(hi - lo))
    org = c + r * rng.normal(size=(n, 3)) / np.linalg.norm(rng.normal(size=(n, 3)), axis=1, keepdims=True)
    target = lo + rng.random((n, 3)) * (hi - lo)
    return np.hstack([org, target - org]).astype(np.float32)


@pytest.mark.parametrize("builder,leaves", [("neural", "bvh"), ("neural", "scene"), ("full", "bvh"),
                                            ("embree", "bvh")])
def test_rays_equal_embreex(koala, builder, leaves):
    embreex = pytest.importorskip("embreex")
    from embreex import rtcore_scene as rtcs
    from embreex.mesh_construction import TriangleMesh
    rays = random_rays(koala, 20000, 4)
    scene = nkd.RayScene(koala.vertices, koala.triangles, builder=builder, leaves=leaves)
    hits = scene.cast_rays(rays)
    es = rtcs.EmbreeScene()
    TriangleMesh(es, koala.vertices[koala.triangles])
    ref = es.run(rays[:, :3].copy(), rays[:, 3:].copy(), output=1)
    ref_hit = ref["primID"] >= 0
    ours_hit = hits["primitive_ids"] != nkd.INVALID_ID
    assert ours_hit.sum() > 1000
    uv = hits["primitive_uvs"]
    grazing = (uv.min(1) < 1e-4) | (uv.sum(1) > 1 - 1e-4)
    ref_uv = np.stack([ref["u"], ref["v"]], 1)
    ref_grazing = (ref_uv.min(1) < 1e-4) | (ref_uv.sum(1) > 1 - 1e-4)
    differ = (ours_hit != ref_hit) & ~(grazing | ref_grazing)
    assert differ.sum() == 0, np.flatnonzero(differ)[:10]
    both = ours_hit & ref_hit
    t_ok = np.isclose(hits["t_hit"][both], ref["tfar"][both], rtol=1e-4)
    assert t_ok.mean() > 0.9999
    same_tri = hits["primitive_ids"][both] == ref["primID"][both].astype(np.uint32)
    # Other triangles only at ties (a shared edge: the same distance) or grazing hits.
    bad = ~same_tri & ~np.isclose(hits["t_hit"][both], ref["tfar"][both], rtol=1e-5) & ~(grazing | ref_grazing)[both]
    assert bad.sum() == 0
    assert np.all(np.isinf(hits["t_hit"][~ours_hit]))
    occ = scene.test_occlusions(rays)
    np.testing.assert_array_equal(occ, ours_hit)
    first = scene.intersects_first(rays[:, :3], rays[:, 3:])
    np.testing.assert_array_equal(first, np.where(ours_hit, hits["primitive_ids"].astype(np.int64), -1))
    np.testing.assert_array_equal(scene.intersects_any(rays[:, :3], rays[:, 3:]), ours_hit)
    assert scene.report["builder"] == builder


def test_ray_shapes_tfar_and_user_ids():
    # Two triangles and a zero-area one between them: ids stay the caller's.
    v = np.array([[0, 0, 1], [1, 0, 1], [0, 1, 1], [0, 0, 2], [1, 0, 2], [0, 1, 2], [5, 5, 5]], np.float32)
    t = np.array([[0, 1, 2], [6, 6, 6], [3, 4, 5]], np.uint32)
    s = nkd.RayScene(v, t, builder="full")
    rays = np.array([[0.2, 0.2, 0, 0, 0, 1], [0.2, 0.2, 1.5, 0, 0, 1], [3, 3, 0, 0, 0, 1]], np.float32)
    h = s.cast_rays(rays.reshape(3, 1, 6))
    assert h["t_hit"].shape == (3, 1) and h["primitive_uvs"].shape == (3, 1, 2)
    assert h["primitive_ids"].ravel().tolist() == [0, 2, nkd.INVALID_ID]
    np.testing.assert_allclose(h["t_hit"].ravel()[:2], [1.0, 0.5])
    np.testing.assert_allclose(h["primitive_normals"][0, 0], [0, 0, 1])
    assert s.cast_rays(rays, tfar=0.9)["primitive_ids"][0] == nkd.INVALID_ID
    assert s.test_occlusions(rays, tnear=1.1).tolist() == [True, False, False]  # z = 2 only from z = 0


def test_bad_meshes_and_rays_raise():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    with pytest.raises(ValueError, match="indexes vertex"):
        nkd.RayScene(v, np.array([[0, 1, 3]], np.uint32), builder="full")
    with pytest.raises(ValueError, match="negative|outside"):
        nkd.RayScene(v, np.array([[0, 1, -1]]), builder="full")
    with pytest.raises(ValueError, match="NaN"):
        nkd.RayScene(np.array([[0, 0, np.nan], [1, 0, 0], [0, 1, 0]], np.float32), np.array([[0, 1, 2]]), builder="full")
    with pytest.raises(ValueError, match="no triangle"):
        nkd.RayScene(np.zeros((3, 3), np.float32), np.array([[0, 1, 2]]), builder="full")
    s = nkd.RayScene(v, np.array([[0, 1, 2]]), builder="full")
    with pytest.raises(ValueError, match="rays"):
        s.cast_rays(np.zeros((3, 5), np.float32))
    with pytest.raises(ValueError, match="1e18|range"):
        s.cast_rays(np.array([[1e30, 0, 0, 1, 0, 0]]))
    with pytest.raises(ValueError, match="quality"):
        nkd.RayScene(v, np.array([[0, 1, 2]]), builder="full", quality="ultra")
    with pytest.raises(ValueError, match="leaves"):
        nkd.RayScene(v, np.array([[0, 1, 2]]), builder="greedy", leaves="scenes")
    for bad in (-0.1, 4.5, float("nan")):
        with pytest.raises(ValueError, match="split_capacity"):
            nkd.RayScene(v, np.array([[0, 1, 2]]), builder="full", split_capacity=bad)


def test_split_capacity_bounds_the_split_references(koala):
    n = len(koala.triangles)
    refs = {}
    for c in (0.0, 0.05, 0.2):
        s = nkd.RayScene(koala.vertices, koala.triangles, builder="full", split_capacity=c)
        assert s.report["split_capacity"] == c
        refs[c] = s.report["references"]
        assert n <= refs[c] <= n + int(n * c) + 1
    assert refs[0.0] == n and refs[0.2] > n  # no room, no split; Embree's budget, some


def test_load_scene_gives_the_cli_counts(koala):
    nkd_bin = os.path.join(BIN, "nkd")
    if not os.path.exists(nkd_bin):
        pytest.skip(f"{nkd_bin} not built")
    info = json.loads(subprocess.run([nkd_bin, "info", SCENE, "--json"], check=True, capture_output=True).stdout)
    assert len(koala.triangles) == info["triangles"] and len(koala.vertices) == info["vertices"]
    assert koala.vertices.dtype == np.float32 and koala.triangles.dtype == np.uint32


def test_help_on_every_public_name():
    for name in ["Device", "KDTree", "RayScene", "Mesh", "Model", "Tree", "load_scene", "load_model",
                 "bundled_model_path", "default_device", "list_devices"]:
        assert getattr(nkd, name).__doc__, name
    for meth in ["query", "query_ball_point", "locate", "save", "load"]:
        assert getattr(nkd.KDTree, meth).__doc__, meth
    for meth in ["cast_rays", "test_occlusions", "intersects_first", "intersects_any"]:
        assert getattr(nkd.RayScene, meth).__doc__, meth


def test_list_devices_gives_selectors_a_device_accepts():
    devs = nkd.list_devices()
    assert devs and all({"selector", "name", "platform"} <= set(d) for d in devs)
    assert nkd.Device(selector=devs[0]["selector"]).name == devs[0]["name"]


def test_mesh_sample_is_deterministic_and_on_the_surface(koala):
    a, b = koala.sample(5000, seed=3), koala.sample(5000, seed=3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, koala.sample(5000, seed=4))
    lo, hi = koala.vertices.min(0), koala.vertices.max(0)
    assert a.dtype == np.float32 and np.all(a >= lo - 1e-5) and np.all(a <= hi + 1e-5)
    with pytest.raises(ValueError):
        koala.sample(0)
