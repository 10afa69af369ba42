"""Properties of the exact, fast and kmeans-exact merges: validity, means, determinism, hard cases."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from jaxlm.contracts.errors import JaxlmError
from jaxlm.merging import METHODS, criterion, merge
from jaxlm.merging.synthetic import lightmap_texels

SETTINGS = settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def clustered(seed: int, n: int, n_centres: int, spread: float, channels: int = 30) -> np.ndarray:
    """float32 (n, channels): points scattered relatively by `spread` around random mixed-sign centres."""
    rng = np.random.default_rng(seed)
    centres = rng.normal(size=(n_centres, channels)) * 10.0 ** rng.uniform(-3, 2, (n_centres, 1))
    which = rng.integers(0, n_centres, n)
    return (centres[which] * (1 + spread * rng.uniform(-1, 1, (n, channels)))).astype(np.float32)


def check(texels, result, eps=0.01, abs_tol=criterion.DEFAULT_ABS_TOL):
    """The output contract: valid, merged == the group means, stats consistent."""
    n = len(texels)
    assert result.group.dtype == np.int32 and result.group.shape == (n,)
    assert result.merged.dtype == np.float32 and result.merged.shape == (result.stats["M"], texels.shape[1])
    assert np.isfinite(result.merged).all()
    v = criterion.validate(texels, result.group, eps, abs_tol, merged=result.merged)
    assert not v, str(v)
    assert result.stats["N"] == n


@pytest.mark.parametrize("method", METHODS)
@SETTINGS
@given(seed=st.integers(0, 2**31), n=st.integers(0, 300), n_centres=st.integers(1, 20),
       spread=st.sampled_from([0.0, 0.002, 0.01, 0.05]), abs_tol=st.sampled_from([0.0, 1e-3]))
def test_valid_and_means(method, seed, n, n_centres, spread, abs_tol):
    texels = clustered(seed, n, n_centres, spread)
    result = merge(texels, method=method, abs_tol=abs_tol, seed=seed % 1000, max_cluster_size=64, progress=False)
    check(texels, result, abs_tol=abs_tol)


@pytest.mark.parametrize("method", METHODS)
def test_same_seed_same_bytes(method):
    texels = lightmap_texels(3000, seed=3, chart_texels=500)
    a = merge(texels, method=method, seed=7, max_cluster_size=1000, progress=False)
    b = merge(texels, method=method, seed=7, max_cluster_size=1000, progress=False)
    assert a.group.tobytes() == b.group.tobytes() and a.merged.tobytes() == b.merged.tobytes()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_exact_and_fast_reach_similar_reductions(seed):
    texels = clustered(seed, 2000, 30, 0.01)
    exact = merge(texels, method="exact", seed=seed, progress=False).stats["reduction"]
    fast = merge(texels, method="fast", seed=seed, progress=False).stats["reduction"]
    assert exact >= fast - 0.05
    assert fast >= exact - 0.10


def hard_cases():
    rng = np.random.default_rng(5)
    base = rng.uniform(0.1, 2.0, (1, 30)).astype(np.float32)
    cases = {
        "identical": np.repeat(base, 500, axis=0),
        "distinct": (1.05 ** np.arange(400, dtype=np.float32)[:, None]) * np.ones((1, 30), np.float32),  # 5 % apart
        "zeros": np.zeros((100, 30), np.float32),
        "mixed_sign": rng.normal(size=(300, 30)).astype(np.float32),
        "denormals": (rng.integers(0, 4, (200, 30)) * np.float32(1e-45)).astype(np.float32),
        "tiny_huge": np.where(rng.random((300, 30)) < 0.5, 1e-30, 1e30).astype(np.float32)
                     * rng.choice([-1, 1], (300, 30)).astype(np.float32),
        "constant_channel": np.concatenate([np.full((300, 1), 0.25, np.float32),
                                            rng.random((300, 29), dtype=np.float32)], axis=1),
        "duplicates": np.repeat(rng.random((20, 30), dtype=np.float32), 15, axis=0),
    }
    for n in (0, 1, 15, 17):
        cases[f"n{n}"] = lightmap_texels(n, seed=n) if n else np.zeros((0, 30), np.float32)
    return cases


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("abs_tol", [0.0, criterion.DEFAULT_ABS_TOL])
@pytest.mark.parametrize("name", list(hard_cases()))
def test_hard_cases(method, abs_tol, name):
    texels = hard_cases()[name]
    result = merge(texels, method=method, abs_tol=abs_tol, max_cluster_size=128, progress=False)
    check(texels, result, abs_tol=abs_tol)
    if name in ("identical", "zeros"):
        assert result.stats["M"] <= -(-len(texels) // 128)  # one group per capped cluster at most
    if name == "distinct":
        assert result.stats["M"] == len(texels)


@pytest.mark.parametrize("method", ["fast", "kmeans-exact"])
def test_more_clusters_than_distinct_points(method):
    texels = np.repeat(np.eye(3, 30, dtype=np.float32) + 1, 10, axis=0)  # 3 distinct points, 30 rows
    result = merge(texels, method=method, max_cluster_size=1, progress=False)  # asks for 30 clusters
    check(texels, result)


@pytest.mark.parametrize("method", ["fast", "kmeans-exact"])
def test_single_huge_cluster_is_split(method):
    texels = np.ones((5000, 30), np.float32)
    result = merge(texels, method=method, max_cluster_size=1000, progress=False)
    check(texels, result)
    assert result.stats["clusters"] == 5 and result.stats["M"] == 5


@pytest.mark.parametrize("bad, message", [
    (np.full((3, 30), np.nan, np.float32), "NaN"),
    (np.full((3, 30), np.inf, np.float32), "NaN or Inf"),
    (np.zeros(30, np.float32), "shape"),
    (np.zeros((3, 30), np.int32), "floating"),
])
def test_bad_texels(bad, message):
    with pytest.raises(JaxlmError, match=message):
        merge(bad, progress=False)


@pytest.mark.parametrize("options", [dict(eps=0), dict(eps=1), dict(eps=-0.5), dict(abs_tol=-1),
                                     dict(method="nope"), dict(max_cluster_size=0)])
def test_bad_options(options):
    with pytest.raises(JaxlmError):
        merge(np.ones((4, 30), np.float32), progress=False, **options)


@pytest.mark.slow
def test_fast_matches_exact_on_200k_lightmap_texels():
    texels = lightmap_texels(200_000, seed=1)
    exact = merge(texels, method="exact", progress=False)
    fast = merge(texels, method="fast", progress=False)
    check(texels, exact)
    check(texels, fast)
    assert fast.stats["reduction"] >= 0.95 * exact.stats["reduction"]


@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 400), channels=st.integers(1, 40))
@SETTINGS
def test_sorted_channels_windows_are_supersets_in_one_channel(seed, n, channels):
    """The exact merge's index (jaxlm.merging.exact.SortedChannels): each window holds every
    alive texel within low..high in all channels (the sketch may pick any channel, but never
    loses one), and only texels within low..high (float32-widened) in one channel; after
    `keep` it answers as an index built on the alive texels alone. Mixed signs, zeros and ties,
    strides cut across channel ends."""
    from jaxlm.merging import exact

    rng = np.random.default_rng(seed)
    texels = clustered(seed, n, 3, 0.3, channels)
    texels[rng.random(texels.shape) < 0.1] = 0.0
    index = exact.SortedChannels(texels)
    alive = rng.random(n) < 0.6
    index.keep(alive)
    alive_ids = np.flatnonzero(alive)
    fresh = exact.SortedChannels(texels[alive_ids])
    p = texels[rng.integers(n, size=5)].astype(np.float64)
    half = np.abs(p) * rng.uniform(0, 0.5, (5, 1)) + rng.uniform(0, 0.1, (5, 1))
    low, high = p - half, p + half
    windows = [np.sort(index.ids[a:b]) for a, b in zip(*index.windows(low, high))]
    fresh_windows = [np.sort(alive_ids[fresh.ids[a:b]]) for a, b in zip(*fresh.windows(low, high))]
    for lo, hi, got, again in zip(low, high, windows, fresh_windows):
        assert alive[got].all() and len(np.unique(got)) == len(got)
        inside = ((texels >= lo) & (texels <= hi)).all(axis=1) & alive
        assert set(np.flatnonzero(inside)) <= set(got)
        in_channel = ((texels[got] >= np.nextafter(lo.astype(np.float32), -np.inf))
                      & (texels[got] <= np.nextafter(hi.astype(np.float32), np.inf)))
        assert in_channel.all(axis=0).any()
        assert np.array_equal(got, again)


def blocks_like(seed: int, n: int, positions: int = 16, channels: int = 6) -> np.ndarray:
    """float32 (n, positions * channels): rows of `positions` texels (position-major) near a few
    mixed-sign block patterns, some rows flat, some exact copies, zeros: what the blocks layout
    merges."""
    rng = np.random.default_rng(seed)
    patterns = clustered(seed, 5, 5, 0.5, positions * channels)
    rows = patterns[rng.integers(0, 5, n)] * (1 + 0.01 * rng.uniform(-1, 1, (n, positions * channels)))
    flat = rng.random(n) < 0.3
    rows[flat] = np.tile(rows[flat, :channels], positions)
    rows[rng.random(n) < 0.2] = rows[0]
    rows[:, rng.random(positions * channels) < 0.1] = 0.0
    return rows.astype(np.float32)


@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 300), eps=st.sampled_from([0.002, 0.01, 0.05]),
       abs_tol=st.sampled_from([0.0, 1e-3]))
@SETTINGS
def test_pooled_index_gives_the_same_groups(seed, n, eps, abs_tol):
    """The exact merge's index of means over 16 positions (pool=16, the blocks layout's) misses
    no candidate: its groups are those of the per-value index (pool=1), bit for bit."""
    from jaxlm.merging import exact

    rows = blocks_like(seed, n)
    plain = exact.exact_merge(rows, eps=eps, abs_tol=abs_tol, seed=seed, progress=False)
    pooled = exact.exact_merge(rows, eps=eps, abs_tol=abs_tol, seed=seed, progress=False, pool=16)
    assert np.array_equal(plain, pooled)
    assert not criterion.validate(rows, pooled, eps, abs_tol)


@given(seed=st.integers(0, 2**31 - 1), eps=st.sampled_from([0.0, 0.003, 0.05]),
       abs_tol=st.sampled_from([0.0, 1e-3]))
@SETTINGS
def test_pooled_windows_hold_every_row_within_the_rule(seed, eps, abs_tol):
    """`pooled_windows` (mean over positions, the reach the mean allowed width): a row within
    the rule of the seed at every value has its mean inside, also for rows at the rule's edge
    exactly (the worst case for rounding)."""
    from jaxlm.merging import exact

    rng = np.random.default_rng(seed)
    seeds = blocks_like(seed, 8).astype(np.float64)
    half = criterion.allowed(seeds, eps, abs_tol)
    at_edge = rng.random(seeds.shape) < 0.7
    edge = (seeds + rng.choice([-1.0, 1.0], seeds.shape) * half * np.where(at_edge, 1.0, rng.random(seeds.shape)))
    edge = edge.astype(np.float32)
    # float32 rounding may step past the edge: one ulp back toward the seed
    out = np.abs(edge - seeds) > half
    edge[out] = np.nextafter(edge[out], seeds[out].astype(np.float32))
    assert criterion.members_ok(edge, seeds, eps, abs_tol).all()
    centre = seeds.reshape(8, 16, -1).mean(axis=1)
    low, high = exact.pooled_windows(seeds, centre, eps, abs_tol, 16)
    means = edge.reshape(8, 16, -1).mean(axis=1, dtype=np.float64)
    assert ((means >= low) & (means <= high)).all()
