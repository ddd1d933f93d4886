# SPDX-License-Identifier: MIT
"""kernels/*.cl through pyopencl against the numpy references."""
import numpy as np
import pytest

pytest.importorskip("pyopencl")
from nkd import reference  # noqa: E402
from nkd.kernels import Kernels  # noqa: E402


@pytest.fixture(scope="module")
def k():
    try:
        return Kernels()
    except Exception as e:  # no OpenCL platform
        pytest.skip(f"no OpenCL device: {e}")


def test_dense_forward_matches_numpy(k):
    rng = np.random.default_rng(1)
    x, w, b = rng.normal(size=(50, 7)), rng.normal(size=(7, 5)), rng.normal(size=5)
    for relu in (0, 1):
        np.testing.assert_allclose(k.dense_forward(x, w, b, relu), reference.dense_forward(x, w, b, relu), rtol=1e-5, atol=1e-5)


def test_dense_forward_tiled_matches_numpy_and_the_untiled_kernel(k):
    rng = np.random.default_rng(4)
    x, w, b = rng.normal(size=(49, 20)), rng.normal(size=(20, 32)), rng.normal(size=32)  # 49 rows: a partial tile
    for relu in (0, 1):
        tiled = k.dense_forward_tiled(x, w, b, relu)
        np.testing.assert_allclose(tiled, reference.dense_forward(x, w, b, relu), rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(tiled, k.dense_forward(x, w, b, relu), rtol=1e-6, atol=1e-6)
    with pytest.raises(ValueError):
        k.dense_forward_tiled(x, w[:, :30], b[:30], 0)


def test_adam_step_matches_numpy(k):
    rng = np.random.default_rng(2)
    p, g = rng.normal(size=100), rng.normal(size=100)
    m, v = np.zeros(100), np.zeros(100)
    for scale in (1.0, 0.25):  # 0.25: a clipped step (nkd-train --clip)
        got = k.adam_step(p, g, m, v, 1, 1e-3, scale)
        want = reference.adam_step(p, g, m, v, 1, 1e-3, scale)
        for a, b in zip(got, want):
            np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-7)


def test_encoder_summary_matches_numpy(k):
    rng = np.random.default_rng(3)
    pts = rng.random((300, 3))
    got = k.encoder_summary_compact(pts, 16)
    lo, hi = pts.min(0), pts.max(0)
    t = [(pts[:, a] - lo[a]) / (hi[a] - lo[a]) for a in range(3)]
    np.testing.assert_allclose(got, reference.encoder_summary_compact(t, 16), atol=1e-6)
    np.testing.assert_allclose(got.sum(1), 1.0, atol=1e-6)


def test_encoder_context_inputs_match_numpy(k):
    rng = np.random.default_rng(5)
    pts = rng.random((200, 3)) * [1.0, 0.25, 3.0] + [0.5, 0.1, 0.0]
    box = np.array([0.0, 0.0, -1.0, 2.0, 0.5, 4.0])
    got = k.encoder_summary_compact(pts, 8, box)
    tight = np.concatenate([pts.min(0), pts.max(0)])
    assert got.shape == (3, 12)
    for a in range(3):
        np.testing.assert_allclose(got[a, 8:], reference.context_inputs(box, tight, a), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(got[:, :8].sum(1), 1.0, atol=1e-6)
