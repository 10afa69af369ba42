"""BC6H modes 1-10 and 12-14: every block decodes in bcdec (imagecodecs) bit-exactly as the
encoder scored it, for every mode and partition, on fuzzed blocks; the mode choice pays."""

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxlm.bc import bc6h, bc6h_modes, image_to_blocks, layout
from jaxlm.bc.synthetic import hdr_scene_image, lighting_image

from test_bc6h import bcdec

N = 256   # fuzzed blocks per kind of data


def fuzz_blocks(rng, signed: bool) -> np.ndarray:
    """float32 (4N,16,3): log-uniform noise over 1e-4..6e4, two hard-edged colours, near-flat
    blocks, and blocks mixing 0, 65504 and tiny values; signs random when signed."""
    noise = 10.0 ** rng.uniform(-4, 4.8, (N, 16, 3))
    a, b = 10.0 ** rng.uniform(-3, 4, (2, N, 1, 3))
    edges = np.where(rng.integers(0, 2, (N, 16, 1)).astype(bool), a, b)
    flat = a * (1 + 0.01 * rng.standard_normal((N, 16, 3)))
    extreme = rng.choice([0.0, 6e-8, 6e-5, 1.0, 65504.0], (N, 16, 3))
    x = np.concatenate([noise, edges, flat, extreme]).astype(np.float32)
    if signed:
        x *= rng.choice([-1.0, 1.0], x.shape)
    return np.clip(x, -65504 if signed else 0, 65504).astype(np.float32)


@partial(jax.jit, static_argnames=("signed", "metric", "two"))
def one_mode(x, table, *, signed, metric, two):
    """The candidate of the single mode in `table` for blocks float32 (3,16,B), in every
    block's best-estimated partition (two-region) or from a plain mode-11 fit (12-14)."""
    (target, interp, tangent), (q0, q1, _, err) = bc6h.mode11_fit(
        x, signed=signed, metric=metric, iterations=1, polish_rounds=0, refine_steps=0,
        learning_rate=256.0)
    b = err.shape[0]
    inf = (jnp.full(b, jnp.inf), jnp.zeros(b, jnp.int32), jnp.zeros((4, 3, b), jnp.int32),
           jnp.zeros(b, jnp.int32), jnp.zeros((16, b), jnp.int32))
    if two:
        partitions = bc6h_modes.best_partitions(interp, 2)
        return bc6h_modes.two_region(inf, partitions, table, target, interp, tangent, signed,
                                     metric, 2, 1)
    e0 = bc6h._unquantize(q0, signed).astype(jnp.float32)
    e1 = bc6h._unquantize(q1, signed).astype(jnp.float32)
    return bc6h_modes.single_region(inf, table, e0, e1, target, interp, tangent, signed,
                                    metric, 1)


def metric_error(data, blocks, signed, metric):
    """Per-block squared metric error of encoded blocks decoded by bcdec, float64 (B,)."""
    decoded = bcdec(data, signed).view(np.float16).astype(np.float64)
    f = (lambda v: np.sign(v) * np.log2(1 + np.abs(v))) if metric == "log" else (lambda v: v)
    return np.sum((f(decoded) - f(blocks.astype(np.float64))) ** 2, axis=(1, 2))


@pytest.mark.parametrize("signed,metric", [(False, "log"),
                                           pytest.param(True, "log", marks=pytest.mark.slow),
                                           pytest.param(True, "linear", marks=pytest.mark.slow)])
def test_every_mode_decodes_as_scored(signed, metric):
    blocks = fuzz_blocks(np.random.default_rng(11 + signed), signed)
    blocks[:8] = 0.0          # all-zero blocks: degenerate fits
    x = jnp.asarray(blocks.transpose(2, 1, 0))
    seen_partitions = set()
    for number in list(bc6h_modes.TWO_REGION_MODES) + list(bc6h_modes.SINGLE_DELTA_MODES):
        two = number <= 10
        err, mode, ends, part, index = (np.asarray(a) for a in one_mode(
            x, bc6h_modes.mode_table((number,)), signed=signed, metric=metric, two=two))
        assert (mode == number).all()
        data = bc6h_modes.pack(mode, ends.transpose(2, 0, 1), part, index.T)
        assert (layout.block_modes(layout.block_bits(data)) == number).all()
        np.testing.assert_array_equal(layout.decode_bits(data, signed), bcdec(data, signed))
        exact = metric_error(data, blocks, signed, metric)
        np.testing.assert_allclose(err, exact, rtol=1e-3, atol=1e-6 if metric == "log" else 1e-3,   # float32 scoring
                                   err_msg=f"mode {number}")
        seen_partitions |= set(part.tolist())
    assert len(seen_partitions) >= 24     # the partition search reaches most of the 32


@pytest.fixture(scope="module")
def mixed_blocks():
    return np.concatenate([image_to_blocks(hdr_scene_image(64, 64, seed=2)),
                           image_to_blocks(lighting_image(64, 64, seed=3))])


@pytest.mark.slow
def test_mode_choice_never_worse_and_pays(mixed_blocks):
    """With mode 11 among the modes no block gets worse than mode 11 alone (same mode-11
    fit); the other modes win blocks and lower the total error."""
    options = dict(iterations=1, polish_rounds=0, refine_steps=0, chunk=1024)
    mode11 = bc6h.encode(mixed_blocks, **options)
    every = bc6h_modes.encode(mixed_blocks, modes=tuple(range(1, 15)), partitions=2, **options)
    np.testing.assert_array_equal(layout.decode_bits(every), bcdec(every, False))
    e11, e_all = (metric_error(d, mixed_blocks, False, "log") for d in (mode11, every))
    assert (e_all <= e11 * (1 + 1e-5) + 1e-9).all()
    assert e_all.sum() < 0.8 * e11.sum()
    modes = layout.block_modes(layout.block_bits(every))
    assert len(set(modes.tolist()) - {11}) >= 5
