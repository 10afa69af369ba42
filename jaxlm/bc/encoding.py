"""`jaxlm encode`: any HDR image (EXR, .hdr, PFM, .npy) to a BC6H DDS with its mip chain.

`encode_image` works in memory; `encode` reads a file and writes the DDS atomically. The
image is sanitized once (NaN/Inf/over 65504 and, for UF16, negatives are counted, warned and
replaced), the chain is box-filtered from the clean image in linear light, every level is
padded to whole blocks by edge replication, and all levels' blocks go through the encoder
of the quality preset in one call.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from jaxlm.bc import bc6h, bc6h_compiled, bc6h_modes, blocks_to_image, image_to_blocks, log_error
from jaxlm.bc.images import read_image
from jaxlm.bc.mipped_dds import chain_bytes
from jaxlm.bc.mips import mip_chain, pad_to_blocks
from jaxlm.contracts.dds import BC6H_SF16, BC6H_UF16
from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.files import atomic_path, check_output

ALL_MODES = tuple(range(1, 15))
# The modes that won at least 1% of the blocks of the benchmark's lightmaps and HDR images
# with every mode tried (4, 5, 8, 9 and 14 won under 0.5%): fast tries only these.
FAST_MODES = (1, 2, 3, 6, 7, 10, 11, 12, 13)
# fast and default skip the delta-coded modes whose deltas the fitted endpoints overflow by
# more than half their range (12-14) or twice it (1-9): such a mode's clamped endpoints
# rarely win: on the benchmark's lightmaps and HDR images these limits changed the total
# error by under 0.002% for 10-35% less time (tighter two-region limits cost the
# lightmaps up to 8%).
SLACKS = dict(delta_slack=0.5, two_region_slack=2.0)
# Each quality preset: (encoder, its options); benchmarks/bc6h.py measures them.
# fast and default run the compiled encoder (bc6h_compiled). fast: mode 11 from the best of
# 3 axis starts with one LS refit (1 start: 26% higher RMSLE on the monastery lightmaps for
# 4% more speed), modes 12-13 quantized from it, FAST_MODES in the best-estimated
# partition, the highest-precision mode that stores it unclamped (and the clamped ones
# above it within SLACKS), and no two-region search for blocks whose one-region error is
# already below 3e-3 (squared log error summed over the block's 48 values). default: 3
# axis starts, LS refit and ±1 polish for every one-region mode (of modes 14, 13, 12 only
# down to the first that holds the mode-11 endpoints unclamped), all modes in the 2 best
# partitions, two LS rounds each, skipped below 1e-3; blocks still above 0.1 are encoded
# again with all modes in 6 partitions, all 10 axis starts and more refits (1-3% of the
# blocks; on the benchmark's 512² lightmaps 15% less squared error for 24% more time, on
# its HDR images 2.5% for 3%; its slacks and first-unclamped budgets left its error
# unchanged on the lightmaps and the sky, +0.05% on the HDR images). best: the JAX
# encoder (bc6h_modes): 8 partitions, every mode, refits, optax refinement of mode 11.
PRESETS = {
    "fast": ("compiled", dict(modes=FAST_MODES, partitions=1, mode_budget=1, skip_below=3e-3,
                              axis_starts=3, iterations=1, polish=False, rounds=0,
                              fit_iterations=1, **SLACKS)),
    "default": ("compiled", dict(modes=ALL_MODES, partitions=2, mode_budget=1,
                                 skip_below=1e-3, axis_starts=3, iterations=1, polish=True,
                                 rounds=1, fit_iterations=2, delta_budget=1, **SLACKS,
                                 retry_above=0.1,
                                 retry=dict(modes=ALL_MODES, partitions=6, axis_starts=10,
                                            iterations=2, rounds=2, fit_iterations=3,
                                            mode_budget=1, delta_budget=1, **SLACKS))),
    "best": ("jax", dict(modes=ALL_MODES, partitions=8, rounds=2, refits=1, iterations=3,
                         polish_rounds=3, refine_steps=16)),
}
FORMATS = {"uf16": BC6H_UF16, "sf16": BC6H_SF16}


@dataclass
class EncodedImage:
    """A BC6H image and its mip chain.

    levels: uint8 payloads, level 0 first (⌈H/4⌉·⌈W/4⌉·16 bytes each); width, height: the
    true size; dxgi_format: BC6H_UF16 or BC6H_SF16; rmsle: level 0's RMSLE (log2(1+|x|))
    against the sanitized input; stats: counts of replaced values (bc6h.sanitize).
    """

    levels: list[np.ndarray]
    width: int
    height: int
    dxgi_format: int
    rmsle: float
    stats: dict = field(default_factory=dict)

    def dds_bytes(self) -> bytes:
        return chain_bytes(self.levels, self.width, self.height, self.dxgi_format)


def encode_image(image: np.ndarray, *, quality: str = "default", mips: bool = True,
                 format: str = "uf16", progress: bool = False) -> EncodedImage:
    """BC6H-encode float (H, W, 3) (any size ≥ 1×1) with, by default, its full mip chain.

    quality: a PRESETS name; format: "uf16" (negatives become 0) or "sf16" (signed).
    """
    if quality not in PRESETS:
        raise JaxlmError(f"encode: quality must be one of {tuple(PRESETS)}, got {quality!r}")
    if format not in FORMATS:
        raise JaxlmError(f"encode: format must be one of {tuple(FORMATS)}, got {format!r}")
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or 0 in image.shape:
        raise JaxlmError(f"encode: image must be (H, W, 3) with H, W ≥ 1, got {image.shape}")
    signed = format == "sf16"
    clean, stats = bc6h.sanitize(image, signed=signed)
    bc6h.warn_counts(stats, "encode")
    levels = mip_chain(clean) if mips else [clean]
    blocks = [image_to_blocks(pad_to_blocks(level)) for level in levels]
    data = encode_blocks(np.concatenate(blocks), quality, signed=signed, progress=progress)
    ends = np.cumsum([0] + [len(b) for b in blocks])
    payloads = [data[s:e].reshape(-1) for s, e in zip(ends[:-1], ends[1:])]
    height, width = image.shape[:2]
    return EncodedImage(payloads, width, height, FORMATS[format],
                        level_rmsle(payloads[0], clean, signed), stats)


def encode_blocks(blocks: np.ndarray, quality: str, *, signed: bool = False,
                  progress: bool = False) -> np.ndarray:
    """4×4 blocks float (B,16,3) → BC6H uint8 (B,16) with the encoder and options of the
    `quality` preset (PRESETS)."""
    if quality not in PRESETS:
        raise JaxlmError(f"encode: quality must be one of {tuple(PRESETS)}, got {quality!r}")
    encoder, options = PRESETS[quality]
    if encoder == "compiled":
        return bc6h_compiled.encode(blocks, signed=signed, progress=progress, **options)
    return bc6h_modes.encode(blocks, signed=signed, progress=progress, **options)


def level_rmsle(payload: np.ndarray, original: np.ndarray, signed: bool) -> float:
    """RMSLE of one decoded level (cropped to original's (H, W)) against original."""
    h, w = original.shape[:2]
    decoded = bc6h.decode(payload, signed=signed).astype(np.float32)
    image = blocks_to_image(decoded, (h + 3) // 4 * 4, (w + 3) // 4 * 4)[:h, :w]
    return float(np.sqrt(np.mean(log_error(image, original) ** 2)))


def encode(source: str | os.PathLike, output: str | os.PathLike, *, quality: str = "default",
           mips: bool = True, format: str = "uf16", progress: bool = False) -> EncodedImage:
    """Read an HDR image file (jaxlm.bc.images), encode it (encode_image) and write the DDS
    `output` atomically. The output policy is checked before any work."""
    check_output(output, inputs=[source], what="-o")
    encoded = encode_image(read_image(source), quality=quality, mips=mips, format=format,
                           progress=progress)
    blob = encoded.dds_bytes()
    with atomic_path(output) as tmp:
        tmp.write_bytes(blob)
    return encoded

