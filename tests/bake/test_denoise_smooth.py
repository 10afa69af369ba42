"""bake/denoise.py's edge-aware smoothing within charts (smooth_charts), on synthetic atlases."""

import numba
import numpy as np

from jaxlm.baker import denoise as dn

from test_denoise import atlas, mc_noise


def flat_normals(n):
    return np.tile([0.0, 0.0, 1.0], (n, 1))


def smooth(values, xy, chart, n_guide=1, normal=None, **kw):
    """smooth_charts' values (its carried variance dropped)."""
    normal = flat_normals(len(xy)) if normal is None else normal
    return dn.smooth_charts(values, n_guide, normal, chart, xy, (128, 128), **kw)[0]


def test_charts_side_by_side_do_not_mix():
    # two touching charts (no padding at all) at levels 1 and 1.05: a 5% step, within reach of
    # the range stop, which only the chart stop keeps apart
    xy, box = atlas((10, 60, 10, 40), (10, 60, 40, 70))
    values = np.where(box[:, None] == 0, 1.0, 1.05).astype(np.float32).repeat(3, 1)
    out = smooth(values, xy, box)
    assert np.array_equal(out, values)


def test_noisy_flat_chart_gets_flat_and_keeps_its_mean():
    xy, box = atlas((4, 124, 4, 124))
    noisy = mc_noise(np.ones(len(xy)), 0.015, seed=1)         # what OIDN leaves at 64 spp
    out = smooth(noisy, xy, box).astype(np.float64)
    assert np.std(out) < np.std(noisy) / 5
    assert abs(out.mean() / noisy.mean(dtype=np.float64) - 1) < 1e-3


def test_a_sharp_step_within_a_chart_stays_sharp():
    # a contact shadow: the chart's left part at 0.5, the right at 1 (each with 1.5% noise)
    xy, box = atlas((4, 124, 4, 124))
    truth = np.where(xy[:, 0] < 64, 0.5, 1.0)
    out = smooth(mc_noise(truth, 0.015, seed=2), xy, box).mean(axis=1)
    for x in (62, 63, 64, 65):
        col = xy[:, 0] == x
        assert abs(np.median(out[col]) / truth[col][0] - 1) < 0.01, x


def test_the_normal_stop_keeps_a_crease_apart():
    # one chart folded in two at x = 64 (a wall meeting a floor), one side twice as bright
    # as the other, but with the range stop off: only the normals keep the sides apart
    xy, box = atlas((4, 124, 4, 124))
    normal = flat_normals(len(xy))
    normal[xy[:, 0] >= 64] = (1.0, 0.0, 0.0)
    values = np.where(xy[:, 0] < 64, 1.0, 2.0)[:, None].repeat(3, 1).astype(np.float32)
    out = smooth(values, xy, box, normal=normal, sigma=1e9)
    np.testing.assert_allclose(out, values, rtol=1e-6)


def test_dark_texels_neither_change_nor_contribute_and_vectors_follow():
    xy, box = atlas((4, 64, 4, 64))
    level = np.where(xy[:, 0] % 7 == 0, 0.0, 1.0)            # dark columns inside a lit chart
    colour = mc_noise(level, 0.02, seed=3)
    vector = np.where(level[:, None] > 0, [0.0, 0.6, 0.8], [5.0, 5.0, 5.0])
    out = smooth(np.concatenate([colour, vector], axis=1), xy, box)
    dark = level == 0
    assert np.array_equal(out[dark], np.concatenate([colour, vector], axis=1)[dark].astype(np.float32))
    np.testing.assert_allclose(out[~dark, 3:], np.broadcast_to([0.0, 0.6, 0.8], (int((~dark).sum()), 3)),
                               atol=1e-6)


def test_same_bytes_on_any_thread_count():
    xy, box = atlas((4, 124, 4, 60), (4, 124, 64, 124))
    values = mc_noise(np.ones(len(xy)), 0.05, seed=4, channels=6)
    first = smooth(values, xy, box, n_guide=2)
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        again = smooth(values, xy, box, n_guide=2)
    finally:
        numba.set_num_threads(threads)
    assert first.tobytes() == again.tobytes()


def test_the_basis_stop_keeps_differently_turned_bases_apart():
    # one flat chart whose RNM basis turns by 90 degrees about the normal at x = 64 (a texture
    # seam): its b_k maps mean other directions there, so with the range stop off only the
    # basis keeps the halves apart
    xy, box = atlas((4, 124, 4, 124))
    basis = np.broadcast_to(np.eye(3), (len(xy), 3, 3)).copy()
    turned = xy[:, 0] >= 64
    basis[turned] = basis[turned][:, :, [1, 0, 2]] * [-1, 1, 1]
    values = np.where(turned, 2.0, 1.0)[:, None].repeat(3, 1).astype(np.float32)
    np.testing.assert_allclose(smooth(values, xy, box, sigma=1e9, basis=basis), values, rtol=1e-6)
    assert not np.allclose(smooth(values, xy, box, sigma=1e9), values, rtol=1e-3)
