# SPDX-License-Identifier: MIT
"""The nkd command line's files checked with numpy: a built tree is a valid tree over its points,
and `nkd query`'s .npy answers equal numpy brute force (distances and (distance, index) order)."""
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


def test_query_answers_equal_numpy_brute_force(workdir):
    rng = np.random.default_rng(5)
    pts = np.round(rng.random((3000, 3)) * 40).astype(np.float32) / 40  # ties on purpose
    qs = rng.random((200, 3)).astype(np.float32)
    np.save(workdir / "p.npy", pts)
    np.save(workdir / "q.npy", qs)
    subprocess.run([NKD, "query", "--points-file", str(workdir / "p.npy"), "--queries", str(workdir / "q.npy"), "--k", "5",
                    "--out-indices", str(workdir / "i.npy"), "--out-dists", str(workdir / "d.npy"), "--squared"],
                   check=True, capture_output=True)
    idx, d2 = np.load(workdir / "i.npy"), np.load(workdir / "d.npy")
    want_i, want_d = reference.knn_brute_force(pts, qs, 5)
    np.testing.assert_array_equal(d2, want_d)
    np.testing.assert_array_equal(idx, want_i)


def test_built_tree_is_valid(workdir):
    scene = os.path.join(os.path.dirname(__file__), "..", "..", "..", "data", "koala_scan.glb")
    out = workdir / "t.nkdt"
    subprocess.run([NKD, "build", scene, "--task", "nn", "--builder", "greedy", "--points", "20000", "--out", str(out)],
                   check=True, capture_output=True)
    header, nodes, idx = files.read_tree(out)
    assert header["version"] == 1 and header["kind"] == 0
    files.check_tree(nodes, idx, 20000)


def test_bad_point_file_is_a_clear_error(workdir):
    np.save(workdir / "bad.npy", np.zeros((4, 2), dtype=np.float32))
    r = subprocess.run([NKD, "query", "--points-file", str(workdir / "bad.npy")], capture_output=True, text=True)
    assert r.returncode == 1
    assert "bad.npy" in r.stderr and "(N, 3)" in r.stderr
