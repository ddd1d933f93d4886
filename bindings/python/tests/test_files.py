# SPDX-License-Identifier: MIT
"""The nkd command line's files checked with numpy: a built tree is a valid tree over its points,
and `nkd query`'s .npy answers equal numpy brute force (distances and (distance, index) order),
for small batches and for batches searched in spatial order or as given; the top check's flag."""
import json
import os
import subprocess

import numpy as np
import pytest

from nkd import files, reference

BIN = os.environ.get("NKD_BIN", os.path.join(os.path.dirname(__file__), "..", "..", "..", "build", "bin"))
NKD = os.path.join(BIN, "nkd")


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    if not os.path.exists(NKD):
        pytest.skip(f"{NKD} not built")
    return tmp_path_factory.mktemp("nkd")


@pytest.mark.parametrize("queries,order", [(200, "spatial"), (5000, "spatial"), (5000, "input")])
def test_query_answers_equal_numpy_brute_force(workdir, queries, order):
    # 5000 queries: a batch searched in spatial order unless --order input
    rng = np.random.default_rng(5)
    pts = np.round(rng.random((3000, 3)) * 40).astype(np.float32) / 40  # ties on purpose
    qs = rng.random((queries, 3)).astype(np.float32)
    np.save(workdir / "p.npy", pts)
    np.save(workdir / "q.npy", qs)
    r = subprocess.run([NKD, "query", "--points-file", str(workdir / "p.npy"), "--queries", str(workdir / "q.npy"),
                        "--k", "5", "--out-indices", str(workdir / "i.npy"), "--out-dists", str(workdir / "d.npy"),
                        "--squared", "--order", order, "--json"], check=True, capture_output=True, text=True)
    assert json.loads(r.stdout)["order"] == order
    idx, d2 = np.load(workdir / "i.npy"), np.load(workdir / "d.npy")
    want_i, want_d = reference.knn_brute_force(pts, qs, 5)
    np.testing.assert_array_equal(d2, want_d)
    np.testing.assert_array_equal(idx, want_i)


def test_query_json_names_the_check_its_tree_was_built_with(workdir):
    rng = np.random.default_rng(8)
    np.save(workdir / "pc.npy", rng.random((20000, 3)).astype(np.float32))
    base = [NKD, "query", "--points-file", str(workdir / "pc.npy"), "--k", "1", "--num-queries", "100",
            "--builder", "neural", "--depth", "4", "--check", "4096", "--json"]
    for pricing in ("sample", "expansion"):
        r = subprocess.run(base + ["--check-pricing", pricing], check=True, capture_output=True, text=True)
        check = json.loads(r.stdout)["build"]["check"]
        assert check["points"] == 4096 and check["pricing"] == pricing
    r = subprocess.run(base[:8] + ["--builder", "greedy", "--json"], check=True, capture_output=True, text=True)
    assert "check" not in json.loads(r.stdout)["build"]  # no top check, no section


def test_built_tree_is_valid(workdir):
    scene = os.path.join(os.path.dirname(__file__), "..", "..", "..", "data", "koala_scan.glb")
    out = workdir / "t.nkdt"
    subprocess.run([NKD, "build", scene, "--task", "nn", "--builder", "greedy", "--points", "20000", "--out", str(out)],
                   check=True, capture_output=True)
    header, nodes, idx = files.read_tree(out)
    assert header["version"] == 2 and header["kind"] == 0
    assert header["fingerprint"]["count"] == 20000 and header["fingerprint"]["hash"] != 0
    files.check_tree(nodes, idx, 20000)


def test_build_checks_the_top_and_refuses_bad_check_flags(workdir):
    scene = os.path.join(os.path.dirname(__file__), "..", "..", "..", "data", "koala_scan.glb")
    base = [NKD, "build", scene, "--task", "nn", "--builder", "greedy", "--points", "20000"]
    r = subprocess.run(base + ["--check", "4000", "--json"], check=True, capture_output=True, text=True)
    report = json.loads(r.stdout)
    v, top = report["check"], report["top"]
    # The greedy top pruned on 4000 of the points: no dearer than it or the greedy builder alone.
    assert v["points"] == 4000 and 0 < v["cost_kept"] <= min(v["cost_top"], v["cost_greedy"])
    assert v["pruned"] >= 0 and v["replaced"] == (v["cost_kept"] == v["cost_greedy"] and v["pruned"] == 1)
    # Each pruned subtree of k >= 1 inner nodes leaves 2k nodes out of the kept top.
    assert top["kept_nodes"] <= top["nodes"] - 2 * v["pruned"] and top["kept_nodes"] % 2 == 1
    # --verify, the old name, is the same flag.
    old = json.loads(subprocess.run(base + ["--verify", "4000", "--json"], check=True, capture_output=True,
                                    text=True).stdout)
    assert old["check"] == report["check"]
    for bad in (["--check", "-1"], ["--check", "x"], ["--check", "most"], ["--check", "10", "--builder", "full"],
                ["--verify", "x"], ["--check", "10", "--verify", "10"]):
        r = subprocess.run(base + bad, capture_output=True, text=True)
        assert r.returncode == 2 and ("--check" in r.stderr or "--verify" in r.stderr), bad


def test_check_all_is_the_best_pruning_and_never_above_the_greedy_builder(workdir):
    # On every point the check's greedy alternative at the root is the greedy builder's own tree,
    # so the kept top expands to at most its cost; the flag means the same as the point count.
    rng = np.random.default_rng(11)
    centres = rng.random((12, 3))
    pts = (centres[rng.integers(0, 12, 20000)] + 0.02 * rng.standard_normal((20000, 3))).astype(np.float32)
    np.save(workdir / "clusters.npy", pts)
    base = [NKD, "build", "--points-file", str(workdir / "clusters.npy"), "--task", "nn", "--json"]

    def run(extra):
        return json.loads(subprocess.run(base + extra, check=True, capture_output=True, text=True).stdout)

    full = run(["--builder", "full"])["final"]["cost"]
    every = run(["--builder", "neural", "--depth", "4", "--check", "all"])
    assert every["check"]["points"] == 20000
    assert every["final"]["cost"] <= full * (1 + 1e-9)
    assert every["final"]["cost"] == pytest.approx(every["check"]["cost_kept"], rel=1e-9)
    assert run(["--builder", "neural", "--depth", "4", "--check", "20000"])["final"] == every["final"]


def test_bad_query_order_is_a_usage_error(workdir):
    np.save(workdir / "p2.npy", np.zeros((10, 3), dtype=np.float32))
    r = subprocess.run([NKD, "query", "--points-file", str(workdir / "p2.npy"), "--order", "morton"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "--order" in r.stderr and "morton" in r.stderr


def test_bad_point_file_is_a_clear_error(workdir):
    np.save(workdir / "bad.npy", np.zeros((4, 2), dtype=np.float32))
    r = subprocess.run([NKD, "query", "--points-file", str(workdir / "bad.npy")], capture_output=True, text=True)
    assert r.returncode == 1
    assert "bad.npy" in r.stderr and "(N, 3)" in r.stderr


def random_scene(rng, n):
    centres = rng.random((n, 1, 3))
    verts = (centres + 0.15 * (rng.random((n, 3, 3)) - 0.5)).reshape(-1, 3).astype(np.float32)
    return verts, np.arange(3 * n, dtype=np.uint32).reshape(n, 3)


def random_rays(rng, n):
    o = rng.random((n, 3)) * 3 - 1
    d = rng.random((n, 3)) - o
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.hstack([o, d]).astype(np.float32)


@pytest.mark.parametrize("builder", ["greedy", "full", "embree"])
def test_trace_hits_equal_numpy_brute_force(workdir, builder):
    rng = np.random.default_rng(7)
    verts, tris = random_scene(rng, 400)
    files.write_gltf(workdir / "s.gltf", verts, tris)
    rays = random_rays(rng, 300)
    np.save(workdir / "rays.npy", rays)
    subprocess.run([NKD, "trace", str(workdir / "s.gltf"), "--rays", str(workdir / "rays.npy"), "--out",
                    str(workdir / "h.npy"), "--builder", builder, "--depth", "3"], check=True, capture_output=True)
    dist, tri = np.load(workdir / "h.npy"), np.load(workdir / "h_tri.npy")
    assert dist.dtype == np.float32 and dist.shape == (300, 1)
    assert tri.dtype == np.int64 and tri.shape == (300, 1)
    want_d, want_t = reference.ray_triangle_brute_force(verts, tris, rays)
    hit = np.isfinite(want_d)
    assert 30 < hit.sum() < 300
    np.testing.assert_array_equal(np.isfinite(dist[:, 0]), hit)
    np.testing.assert_array_equal(tri[:, 0] >= 0, hit)
    np.testing.assert_allclose(dist[hit, 0], want_d[hit], rtol=1e-4)
    assert (tri[hit, 0] == want_t[hit]).mean() > 0.99  # random triangles: ties are rare


def test_trace_any_hit_agrees_with_closest(workdir):
    rng = np.random.default_rng(8)
    verts, tris = random_scene(rng, 200)
    files.write_gltf(workdir / "a.gltf", verts, tris)
    np.save(workdir / "r.npy", random_rays(rng, 200))
    for extra, out in (([], "c.npy"), (["--any"], "o.npy")):
        subprocess.run([NKD, "trace", str(workdir / "a.gltf"), "--rays", str(workdir / "r.npy"), "--out",
                        str(workdir / out), "--builder", "greedy"] + extra, check=True, capture_output=True)
    np.testing.assert_array_equal(np.isfinite(np.load(workdir / "c.npy")), np.load(workdir / "o.npy") == 0)


def test_bad_ray_file_is_a_clear_error(workdir):
    np.save(workdir / "r3.npy", np.zeros((4, 3), dtype=np.float32))
    scene = os.path.join(os.path.dirname(__file__), "..", "..", "..", "data", "koala_scan.glb")
    r = subprocess.run([NKD, "trace", scene, "--rays", str(workdir / "r3.npy"), "--out", str(workdir / "x.npy")],
                       capture_output=True, text=True)
    assert r.returncode == 1
    assert "r3.npy" in r.stderr and "(N, 6)" in r.stderr


def test_render_writes_png_and_wave_times(workdir):
    import json

    scene = os.path.join(os.path.dirname(__file__), "..", "..", "..", "data", "koala_scan.glb")
    out = workdir / "k.png"
    r = subprocess.run([NKD, "render", scene, "--builder", "greedy", "--width", "40", "--height", "24", "--out", str(out),
                        "--json"], check=True, capture_output=True, text=True)
    j = json.loads(r.stdout)
    bounces = [w["bounce"] for w in j["waves"]]
    assert bounces == list(range(len(bounces))) and 2 <= len(bounces) <= 5  # waves end when no path is left
    assert j["waves"][0]["rays"] == 40 * 24 * 2
    assert all(w["ms"] >= 0 for w in j["waves"])
    assert open(out, "rb").read(8) == b"\x89PNG\r\n\x1a\n"
    bad = subprocess.run([NKD, "render", scene, "--view", "nowhere"], capture_output=True, text=True)
    assert bad.returncode == 2 and "outside" in bad.stderr
