"""The compiled BC6H encoder: every mode decodes in bcdec (imagecodecs) bit-exactly as the
encoder scored it, its packing agrees with the numpy packer, and the mode choice pays."""

import numpy as np
import pytest

from jaxlm.bc import bc6h, bc6h_compiled, bc6h_modes, layout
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
            bc6h_compiled._pack_block(number, ends, partition, index, out)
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


@pytest.mark.parametrize("options,match", [(dict(modes=(0,)), "modes"),
                                           (dict(partitions=33), "partitions"),
                                           (dict(axis_starts=0), "axis_starts"),
                                           (dict(metric="l1"), "metric")])
def test_bad_options(options, match):
    with pytest.raises(JaxlmError, match=match):
        bc6h_compiled.encode(np.zeros((4, 16, 3), np.float32), **options)
