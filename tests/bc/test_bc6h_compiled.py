"""The compiled BC6H encoder: every mode decodes in bcdec (imagecodecs) bit-exactly as the
encoder scored it, its packing agrees with the numpy packer, and the mode choice pays."""

import numba
import numpy as np
import pytest

from jaxlm.bc import bc6h, bc6h_compiled, bc6h_modes, layout
from jaxlm.bc.encoding import PRESETS, SLACKS
from jaxlm.contracts.errors import JaxlmError

from test_bc6h import bcdec
from test_bc6h_modes import fuzz_blocks, metric_error, mixed_blocks  # noqa: F401 (fixture)


@pytest.mark.parametrize("signed,metric", [(False, "log"), (True, "log"), (True, "linear")])
def test_every_mode_decodes_as_scored(signed, metric):
    blocks = fuzz_blocks(np.random.default_rng(21 + signed), signed)
    blocks[:8] = 0.0          # all-zero blocks: degenerate fits
    x, _ = bc6h.sanitize(blocks, signed=signed)
    seen_partitions = set()
    for number in range(1, 15):
        data, err, mode = bc6h_compiled.encode_scored(
            x, modes=(number,), partitions=3, signed=signed, metric=metric)
        assert (mode == number).all()
        bits = layout.block_bits(data)
        assert (layout.block_modes(bits) == number).all()
        np.testing.assert_array_equal(layout.decode_bits(data, signed), bcdec(data, signed))
        np.testing.assert_allclose(err, metric_error(data, blocks, signed, metric), rtol=1e-9,
                                   atol=1e-12, err_msg=f"mode {number}")   # float64 scoring
        if number <= 10:
            seen_partitions |= set(layout.read_fields(layout.MODES[number], bits)[:, 12].tolist())
    assert len(seen_partitions) >= 24     # the partition ranking reaches most of the 32


def test_weighted_encode_scores_the_weighted_error_and_lowers_it(mixed_blocks):  # noqa: F811
    """With texel weights (a few heavy texels, some zero) the default preset's scored errors
    are the weighted errors of what bcdec decodes, its total weighted error is below that of
    the same preset without weights, all-ones weights give the unweighted bytes, and bad
    weights are one clear error."""
    rng = np.random.default_rng(4)
    weights = rng.choice([0.0, 1.0, 1.0, 30.0], size=(len(mixed_blocks), 16))
    x, _ = bc6h.sanitize(mixed_blocks)
    options = {k: v for k, v in PRESETS["default"][1].items() if "retry" not in k}
    data, err, _ = bc6h_compiled.encode_scored(x, weights=weights, **options)
    decoded = bcdec(data, False).view(np.float16).astype(np.float64)
    per_texel = np.sum((np.log2(1 + decoded) - np.log2(1 + x.astype(np.float64))) ** 2, axis=2)
    np.testing.assert_allclose(err, np.sum(weights * per_texel, axis=1), rtol=1e-9, atol=1e-12)

    def weighted_total(encoded):
        d = bcdec(encoded, False).view(np.float16).astype(np.float64)
        return np.sum(weights * np.sum((np.log2(1 + d) - np.log2(1 + x.astype(np.float64))) ** 2, axis=2))

    plain = bc6h_compiled.encode(mixed_blocks, **PRESETS["default"][1])
    weighted = bc6h_compiled.encode(mixed_blocks, weights=weights, **PRESETS["default"][1])
    assert weighted_total(weighted) < 0.9 * weighted_total(plain)
    ones = bc6h_compiled.encode(mixed_blocks, weights=np.ones((len(x), 16)), **PRESETS["default"][1])
    np.testing.assert_array_equal(ones, plain)
    for bad in (weights[:, :8], np.where(weights > 1, np.nan, weights), -weights):
        with pytest.raises(JaxlmError, match="weights must"):
            bc6h_compiled.encode(mixed_blocks, weights=bad, **PRESETS["default"][1])


def test_pack_block_agrees_with_pack():
    rng = np.random.default_rng(5)
    out = np.empty(16, np.uint8)
    for number in range(1, 15):
        mode = layout.MODES[number]
        top = (1 << mode.endpoint_bits) - 1
        for _ in range(20):
            ends = np.zeros((4, 3), np.int64)
            ends[0] = rng.integers(0, top + 1, 3)
            hi = np.array([(1 << (d - 1)) - 1 for d in mode.delta_bits])
            for e in range(1, 2 * mode.regions):
                ends[e] = (np.clip(ends[0] + rng.integers(-hi - 1, hi + 1), 0, top)
                           if mode.transformed else rng.integers(0, top + 1, 3))
            partition = int(rng.integers(0, 32)) if mode.regions == 2 else 0
            index = rng.integers(0, 1 << mode.index_bits, 16)
            index[0] >>= 1
            if mode.regions == 2:
                index[layout.ANCHOR2[partition]] >>= 1
            bc6h_compiled._pack_block(number, ends, partition, index, out,
                                      np.empty(2, np.uint64))
            expected = bc6h_modes.pack(np.array([number]), ends[None], np.array([partition]),
                                       index[None])[0]
            np.testing.assert_array_equal(out, expected, err_msg=f"mode {number}")


def test_presets_never_worse_than_mode11_and_pay(mixed_blocks):  # noqa: F811
    """With mode 11 among the modes no block is worse than the same mode-11 fit alone; the
    other modes win blocks and lower the total error; the bytes are the same twice."""
    options = dict(partitions=2, axis_starts=3, iterations=1, rounds=1, skip_below=1e-3,
                   mode_budget=1)
    mode11 = bc6h_compiled.encode(mixed_blocks, modes=(11,), **options)
    every = bc6h_compiled.encode(mixed_blocks, modes=tuple(range(1, 15)), **options)
    np.testing.assert_array_equal(every, bc6h_compiled.encode(mixed_blocks,
                                                              modes=tuple(range(1, 15)),
                                                              **options))
    np.testing.assert_array_equal(layout.decode_bits(every), bcdec(every, False))
    e11, e_all = (metric_error(d, mixed_blocks, False, "log") for d in (mode11, every))
    assert (e_all <= e11 * (1 + 1e-9) + 1e-12).all()
    assert e_all.sum() < 0.8 * e11.sum()
    assert len(set(layout.block_modes(layout.block_bits(every)).tolist()) - {11}) >= 5


def test_polish_matches_the_texel_sum():
    """The ±1 polish, which sums each candidate's error per index in use, picks the pair a
    direct per-texel sum over all nine candidates picks (indices fixed, per channel), with
    texel weights (some zero) in a third of the trials."""
    rng = np.random.default_rng(9)
    table = bc6h_compiled.metric_table("log")
    scratch = bc6h_compiled._scratch()
    weights = layout.WEIGHTS4.astype(np.int64)
    for trial in range(200):
        bits = (10, 11, 12, 16)[trial % 4]
        top = (1 << bits) - 1
        q0, q1 = rng.integers(0, top + 1, (2, 3))
        index = rng.integers(0, 16, 16) if trial % 2 else rng.integers(5, 9, 16)
        target = np.log2(1 + rng.uniform(0, 2e4, (16, 3)))
        texel_weight = np.ones(16) if trial % 3 else rng.uniform(0, 50, 16) * (rng.random(16) < 0.7)
        got0, got1 = q0.copy(), q1.copy()
        bc6h_compiled._polish(got0, got1, bits, index, np.full(3, -1, np.int64), target,
                              texel_weight, False, table, scratch)
        for c in range(3):
            best = None
            for a in (-1, 0, 1):
                for b in (-1, 0, 1):
                    c0, c1 = np.clip([q0[c] + a, q1[c] + b], 0, top)
                    u0, u1 = (layout.unquantize(np.array([v]), bits, False)[0].astype(np.int64)
                              for v in (c0, c1))
                    v = (u0 * (64 - weights[index]) + u1 * weights[index] + 32) >> 6
                    err = np.sum(texel_weight * (table[(v * 31) >> 6] - target[:, c]) ** 2)
                    if best is None or err < best[0] * (1 - 1e-12):
                        best = (err, c0, c1)
            assert (got0[c], got1[c]) == best[1:], (trial, c)


def test_same_bytes_at_any_thread_count(mixed_blocks):  # noqa: F811
    """Each block is encoded alone: the default preset's bytes do not depend on how many
    threads share the blocks."""
    options = {k: v for k, v in PRESETS["default"][1].items() if "retry" not in k}
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = bc6h_compiled.encode(mixed_blocks, **options)
    finally:
        numba.set_num_threads(threads)
    np.testing.assert_array_equal(one, bc6h_compiled.encode(mixed_blocks, **options))


def test_slacks_skip_only_losing_modes(mixed_blocks):  # noqa: F811
    """Not scoring the delta-coded modes that the fitted endpoints overflow by more than
    the presets' slacks costs under 0.5% of the error of scoring every mode, and with no
    mode left to score a block still gets one (mode 12 alone, any slack)."""
    options = {k: v for k, v in PRESETS["default"][1].items()
               if "retry" not in k and k not in SLACKS}
    full = bc6h_compiled.encode(mixed_blocks, **options)
    gated = bc6h_compiled.encode(mixed_blocks, **options, **SLACKS)
    e_full, e_gated = (metric_error(d, mixed_blocks, False, "log").sum() for d in (full, gated))
    assert e_gated <= 1.005 * e_full
    x, _ = bc6h.sanitize(mixed_blocks, signed=False)
    _, err, mode = bc6h_compiled.encode_scored(x, modes=(12,), partitions=0, delta_slack=0.0)
    assert (mode == 12).all() and np.isfinite(err).all()


@pytest.mark.parametrize("options,match", [(dict(modes=(0,)), "modes"),
                                           (dict(partitions=33), "partitions"),
                                           (dict(axis_starts=0), "axis_starts"),
                                           (dict(metric="l1"), "metric"),
                                           (dict(delta_slack=-0.5), "delta_slack"),
                                           (dict(two_region_slack=np.nan), "two_region_slack")])
def test_bad_options(options, match):
    with pytest.raises(JaxlmError, match=match):
        bc6h_compiled.encode(np.zeros((4, 16, 3), np.float32), **options)
