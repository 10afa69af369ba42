"""BC6H encoder benchmark: jaxlm's presets against Intel's ISPC encoder, and studies of jaxlm's own.

Run from the repository root:
    flock /tmp/jaxlm-heavy.lock python -m benchmarks.bc6h [--baked BAKED.npz | --monastery 512]

The default section, `compare`, encodes the same textures with jaxlm (each --quality preset
of `jaxlm encode`) and ISPCTextureCompressor (PyPI ispc-texcomp, each BC6H profile), decodes
every result with imagecodecs (bcdec) and prints per encoder RMSLE (log2(1+x)), PSNR in that
log space (peak: the texture's largest log value), the 99th percentile of the per-texel error
(RMS over the three channels, log space), Mtexel/s (wall clock, after a warm-up call that
compiles) and the cores it kept busy (process CPU time / wall time). Textures: lightmaps (a
bake's lighting maps in their original atlas, empty texels filled from the nearest covered
one and left out of the errors: the monastery bake of --monastery SIZE in the benchmark data,
or --baked; synthetic lightmap-like images when neither is given) and HDR images with hard
edges and highlights (jaxlm.bc.synthetic.hdr_scene_image), and a clear sky with small bright
sources (sky_image), a different kind of HDR image the presets were not tuned on.

--sections stages splits the compiled presets' (fast, default) time into the parts of their
search: CPU µs per block on one thread for mode 11 alone, then with modes 12-14, modes 1-10
and the retry of the hardest blocks added, on the compare section's data.

The other sections (--sections speed refine two-region direction) study jaxlm's encoder
itself: blocks come from the bake (texels scattered into the atlas by texel_xy; only fully
covered 4×4 blocks are used: jaxlm.studies.bc_blocks) or the synthetic lightmap-like
images. Timings are medians of --repeats runs after a warm-up (compilation excluded).
"""

from __future__ import annotations

import argparse
import os
import time
from functools import partial

import jax
import jax.numpy as jnp
import numba
import numpy as np

from jaxlm import bc
from jaxlm.bc import bc6h, bc6h_compiled, bc6h_modes, layout
from jaxlm.bc.encoding import PRESETS, encode_blocks
from jaxlm.bc.synthetic import direction_image, hdr_scene_image, lighting_image, sky_image
from jaxlm.contracts.arrays import fill_index
from jaxlm.contracts.baked import Baked
from jaxlm.contracts.channels import CONFIGS, map_columns, texture_columns
from jaxlm.studies.bc_blocks import atlas_blocks, lighting_blocks
from jaxlm.studies.data import monastery_bake
from jaxlm.studies.timing import median_time

TEXTURE_BLOCKS = 750_000  # 12 M texels
ISPC_PROFILES = ("veryfast", "fast", "basic", "slow", "veryslow")
COMPARE_MAPS = ("hq_dom", "hq_b0")


# ---------------------------------------------------------------- jaxlm against ISPC

def atlas_maps(baked: Baked, names) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(name, float32 (H4, W4, 3) image, bool (H4, W4) covered) of lighting maps `names` in the
    bake's atlas cropped to multiples of 4; empty texels hold their nearest covered texel's
    value, as bake/io.py writes the EXR maps."""
    (w, h), xy = baked.atlas_size, baked.texel_xy
    fill = fill_index(xy, baked.atlas_size)
    covered = np.zeros((h, w), bool)
    covered[xy[:, 1], xy[:, 0]] = True
    h4, w4 = h // 4 * 4, w // 4 * 4
    return [(name, np.ascontiguousarray(baked.texels[:, texture_columns(name)][fill][:h4, :w4]),
             covered[:h4, :w4]) for name in names]


def compare_textures(baked, side, seed):
    """The compare section's data sets: {title: [(name, image, covered or None)]}."""
    if baked is not None:
        lightmaps = atlas_maps(baked, COMPARE_MAPS)
        title = f"lightmaps: {baked.source}, maps {', '.join(COMPARE_MAPS)} (covered texels)"
    else:
        lightmaps = [(f"synthetic {seed + k}", lighting_image(side, side, seed=seed + k), None)
                     for k in range(2)]
        title = f"lightmaps: synthetic lightmap-like {side}x{side}, 2 images"
    hdr = [(f"scene {seed + k}", hdr_scene_image(side, side, seed=seed + k), None)
           for k in range(2)]
    sky = [(f"sky {seed}", sky_image(side, side, seed=seed), None)]
    return {title: lightmaps,
            f"HDR images: synthetic sky, sun, hard shadows, glints {side}x{side}, 2 images": hdr,
            f"HDR sky: smooth gradient, small sun, point lights {side}x{side}, 1 image "
            "(not used to tune)": sky}


def ispc_encode(image: np.ndarray, profile: str) -> bytes:
    """BC6H (UF16) blocks of float32 (H, W, 3), sides multiples of 4, by ISPC's `profile`."""
    import ispc_texcomp as ispc

    h, w = image.shape[:2]
    rgba = np.concatenate([image, np.ones((h, w, 1), np.float32)], -1).astype(np.float16)
    surface = ispc.RGBASurface(rgba.tobytes(), w, h, w * 8)
    return ispc.compress_blocks_bc6h(surface, ispc.BC6HEncSettings.from_profile(profile))


def jaxlm_encode(image: np.ndarray, preset: str) -> bytes:
    """BC6H (UF16) blocks of float32 (H, W, 3), sides multiples of 4, with a `jaxlm encode` preset."""
    return encode_blocks(bc.image_to_blocks(image), preset).tobytes()


def bcdec(data: bytes, h: int, w: int) -> np.ndarray:
    """imagecodecs' (bcdec) decoding of BC6H UF16 blocks of an h×w image: float32 (h, w, 3)."""
    import imagecodecs

    return np.asarray(imagecodecs.bcn_decode(data, 6, shape=(h, w, 3)), np.float32)


def timed(fn):
    """(result, wall seconds, cores busy = process CPU seconds / wall seconds) of fn()."""
    wall, cpu = time.perf_counter(), time.process_time()
    result = fn()
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return result, wall, cpu / wall


def log_errors(decoded: np.ndarray, image: np.ndarray, covered) -> tuple[np.ndarray, float]:
    """Per-texel RMS log2(1+x) error over the channels, float64 (T,), of the covered texels
    (all when covered is None), and the largest log value of the original there."""
    err = bc.log_error(decoded, image)
    peak = np.log2(1.0 + image.astype(np.float64))
    if covered is not None:
        err, peak = err[covered], peak[covered]
    return np.sqrt(np.mean(err.reshape(-1, 3) ** 2, axis=1)), float(peak.max())


def compare_row(results) -> tuple[float, float, float]:
    """RMSLE, log-space PSNR (dB) and p99 per-texel error pooled over [(errors, peak)]."""
    err = np.concatenate([e for e, _ in results])
    mse = np.mean(err ** 2)
    peak = max(p for _, p in results)
    return float(np.sqrt(mse)), float(10 * np.log10(peak ** 2 / mse)), float(np.percentile(err, 99))


def compare_encoders(textures, presets, profiles):
    """Rows {encoder: (RMSLE, PSNR, p99, Mtexel/s, cores)} over the textures [(name, image,
    covered)]; each encoder runs once untimed first (JIT compilation, caches)."""
    encoders = {f"jaxlm {p}": partial(jaxlm_encode, preset=p) for p in presets}
    encoders.update({f"ISPC {p}": partial(ispc_encode, profile=p) for p in profiles})
    rows = {}
    for label, encode in encoders.items():
        encode(textures[0][1])
        errors, seconds, cpu, texels = [], 0.0, 0.0, 0
        for _, image, covered in textures:
            h, w = image.shape[:2]
            data, wall, cores = timed(lambda: encode(image))
            seconds += wall
            cpu += wall * cores
            texels += h * w
            errors.append(log_errors(bcdec(data, h, w), image, covered))
        rows[label] = (*compare_row(errors), texels / seconds / 1e6, cpu / seconds)
    return rows


def compare_table(baked, side, presets, profiles, seed):
    for title, textures in compare_textures(baked, side, seed).items():
        print(f"\n## {title}")
        print("every result decoded by imagecodecs (bcdec); errors in log2(1+x); "
              "Mtexel/s wall clock after a warm-up")
        print(f"{'encoder':16s} {'RMSLE':>9s} {'PSNR dB':>8s} {'p99 err':>9s} {'Mtexel/s':>9s} "
              f"{'cores':>6s} {'Mt/s/core':>10s}")
        for label, (err, psnr, p99, speed, cores) in compare_encoders(textures, presets,
                                                                     profiles).items():
            print(f"{label:16s} {err:9.5f} {psnr:8.2f} {p99:9.5f} {speed:9.3f} {cores:6.2f} "
                  f"{speed / cores:10.3f}")


# ---------------------------------------------------------------- the compiled presets, by stage

def stage_options(preset: str) -> dict:
    """{stage: bc6h_compiled.encode options} of a compiled preset, each stage adding one
    part of its search to the one before: mode 11, modes 12-14, modes 1-10, the retry."""
    options = dict(PRESETS[preset][1])
    first = {k: v for k, v in options.items() if k not in ("retry", "retry_above")}
    one = [m for m in first["modes"] if m >= 11]
    return {"mode 11": dict(first, modes=(11,), partitions=0),
            "+ modes 12-14": dict(first, modes=tuple(one), partitions=0),
            "+ modes 1-10": first,
            "+ retry (the preset)": options}


def stages_table(baked, side, presets, repeats, seed):
    """CPU µs per block of each stage of the compiled presets on every compare data set, one
    thread, stages interleaved over `repeats` runs (the medians: the machine is shared),
    the squared log error summed over the blocks (every texel), the share of blocks each
    mode family won and the share retried."""
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    print("\n## Where the compiled presets' time goes: CPU µs per block, one thread, "
          f"median of {repeats} interleaved runs")
    print(f"{'data':10s} {'preset':8s} {'stage':22s} {'µs/block':>9s} {'added':>7s} "
          f"{'sq. error':>10s}  won by 11 / 12-14 / 1-10, retried")
    try:
        for title, textures in compare_textures(baked, side, seed).items():
            x, _ = bc6h.sanitize(np.concatenate([bc.image_to_blocks(im) for _, im, _ in
                                                 textures]), signed=False)
            for preset in [p for p in presets if PRESETS[p][0] == "compiled"]:
                stages = stage_options(preset)
                cpu = {name: [] for name in stages}
                for name, options in stages.items():
                    bc6h_compiled.encode(x[:64], **options)          # compile / load
                for _ in range(repeats):
                    for name, options in stages.items():
                        start = time.process_time()
                        data = bc6h_compiled.encode(x, **options)
                        cpu[name].append(time.process_time() - start)
                modes = layout.block_modes(layout.block_bits(data))
                first = bc6h_compiled.encode_scored(x, **stages["+ modes 1-10"])[1]
                won = [np.mean(f(modes)) for f in (lambda m: m == 11, lambda m: m > 11,
                                                   lambda m: m < 11)]
                retried = np.mean(first > PRESETS[preset][1].get("retry_above", np.inf))
                before = 0.0
                for name in stages:
                    us = np.median(cpu[name]) / len(x) * 1e6
                    err = block_sq_error(bc6h_compiled.encode(x, **stages[name]), x).sum()
                    tail = (f"  {won[0]:.0%} / {won[1]:.0%} / {won[2]:.0%}, {retried:.1%}"
                            if name == "+ retry (the preset)" else "")
                    print(f"{title.split(':')[0][:10]:10s} {preset:8s} {name:22s} {us:9.2f} "
                          f"{us - before:7.2f} {err:10.3f}{tail}")
                    before = us
    finally:
        numba.set_num_threads(threads)


# ---------------------------------------------------------------- data

def direction_images(baked: Baked | None, seed: int) -> tuple[list[np.ndarray], str]:
    """Direction maps to encode and where they come from: per config, the bake's fully covered
    dir blocks as a 4-pixel-wide strip, or a synthetic 512² direction image (unlit: 0)."""
    if baked is not None:
        strips = [atlas_blocks(baked, map_columns(c, "dir")) for c in CONFIGS]
        return ([bc.blocks_to_image(s, 4, 4 * len(s)) for s in strips],
                f"{baked.source} (2 direction maps, covered blocks)")
    image = direction_image(512, 512, seed=seed)
    image[lighting_image(512, 512, seed=seed + 1)[..., 0] < 0.01] = 0   # unlit: dir = 0
    return [image], "synthetic directions 512x512 (unlit texels = 0)"


# ---------------------------------------------------------------- exhaustive mode-11 reference

def _score_pairs(q0, q1, target):
    """Errors of endpoint pairs (3,P) against targets (3,16,P): (P,) float32."""
    return bc6h._pick(bc6h._palette_metric(q0, q1, False, "log"), target)[1]


@jax.jit
def _grid_search(target, qt, grid_steps):
    """One block: every pair of endpoints from a per-channel grid over [min−2, max+2].

    target (3,16) metric values, qt (3,16) each texel's own 10-bit value, grid_steps (K,)
    in [0,1]. Returns the best pair (3,), (3,) and its error.
    """
    lo = jnp.clip(qt.min(1) - 2, 0, 1023)
    hi = jnp.clip(qt.max(1) + 2, 0, 1023)
    grid = jnp.round(lo[:, None] + (hi - lo)[:, None] * grid_steps[None]).astype(jnp.int32)
    k = grid_steps.shape[0]
    colours = jnp.stack(jnp.meshgrid(grid[0], grid[1], grid[2], indexing="ij")).reshape(3, -1)
    q0 = jnp.repeat(colours, k ** 3, axis=1)
    q1 = jnp.tile(colours, (1, k ** 3))
    err = _score_pairs(q0, q1, jnp.broadcast_to(target[..., None], (3, 16, q0.shape[1])))
    best = jnp.argmin(err)
    return q0[:, best], q1[:, best], err[best]


@jax.jit
def _descent_step(q0, q1, err, target, moves):
    """Best single-coordinate move (any endpoint, any channel, by any of `moves`) per block.

    q0, q1 (3,B), err (B,), target (3,16,B). Every candidate is scored with a full index
    choice. Returns the improved (q0, q1, err).
    """
    b = q0.shape[1]
    cands0, cands1 = [], []
    for which in range(2):
        for c in range(3):
            for m in moves:
                d = jnp.zeros((3, 1), jnp.int32).at[c].set(m)
                cands0.append(q0 + d * (which == 0))
                cands1.append(q1 + d * (which == 1))
    n = len(cands0)
    c0 = jnp.clip(jnp.concatenate(cands0, 1), 0, 1023)
    c1 = jnp.clip(jnp.concatenate(cands1, 1), 0, 1023)
    e = _score_pairs(c0, c1, jnp.tile(target, (1, 1, n))).reshape(n, b)
    best = jnp.argmin(e, axis=0)
    pick = best * b + jnp.arange(b)
    better = e[best, jnp.arange(b)] < err
    return (jnp.where(better, c0[:, pick], q0), jnp.where(better, c1[:, pick], q1),
            jnp.where(better, e[best, jnp.arange(b)], err))


def exhaustive_reference(blocks: np.ndarray, starts: list[np.ndarray], grid: int,
                         radius: int) -> np.ndarray:
    """Best mode-11 endpoints found by grid search + exhaustive coordinate descent.

    blocks float32 (B,16,3) (clean, non-negative); starts: extra starting points, encoded
    blocks uint8 (B,16) (e.g. the encoder's own output). Returns the per-block squared log
    error sum, float64 (B,).
    """
    x = jnp.asarray(blocks.transpose(2, 1, 0))
    target, interp, _ = bc6h._targets(x, False, "log")
    qt = bc6h._quantize(interp, False)
    steps = jnp.linspace(0.0, 1.0, grid)
    found = [_grid_search(target[..., i], qt[..., i], steps) for i in range(len(blocks))]
    candidates = [(jnp.stack([f[0] for f in found], 1), jnp.stack([f[1] for f in found], 1))]
    for data in starts:  # endpoints straight from the bits of mode-11 blocks
        fields = layout.read_fields(bc6h.MODE11, layout.block_bits(data))
        candidates.append((jnp.asarray(fields[:, 0:3].T, jnp.int32),
                           jnp.asarray(fields[:, 3:6].T, jnp.int32)))
    moves = tuple(m for m in range(-radius, radius + 1) if m)
    best = None
    for q0, q1 in candidates:
        err = _score_pairs(q0, q1, target)
        for _ in range(200):
            q0, q1, new = _descent_step(q0, q1, err, target, moves)
            if not bool(jnp.any(new < err)):
                break
            err = new
        best = err if best is None else jnp.minimum(best, err)
    return np.asarray(best, np.float64)


# ---------------------------------------------------------------- do two-region modes pay?

_W3 = jnp.asarray(layout.WEIGHTS3, jnp.int32)
_PARTITIONS = jnp.asarray(layout.PARTITIONS, jnp.int32)


@partial(jax.jit, static_argnames="quantize")
def two_region_bound(x, quantize):
    """Two-region error per block: best of the 32 partitions, 3-bit indices, each subset's
    endpoints fitted by weighted LS.

    quantize False: endpoints at full 16-bit precision (better than any real mode 1-10
    block). True: endpoints rounded to 10 bits, as mode 1 stores w, and a partition counts
    only if mode 1's 5-bit signed deltas (−16..15 from w) can hold the other three endpoints
    (a realistic estimate of mode 1; modes 2-10 have fewer bits).
    x: float32 (3,16,B) clean non-negative blocks. Returns squared log error sum (B,),
    inf where no partition fits.
    """
    target, interp, weight = bc6h._targets(x, False, "log")

    def endpoints(e):
        if quantize:
            return bc6h._unquantize(bc6h._quantize(e, False), False)[:, None]
        return jnp.clip(jnp.round(e), 0, 65535).astype(jnp.int32)[:, None]

    def fit_subset(member):               # member bool (16,) → texel errors (16,B), q (3,B) ×2
        m = member[None, :, None]
        e0 = jnp.min(jnp.where(m, interp, jnp.inf), axis=1)
        e1 = jnp.max(jnp.where(m, interp, -jnp.inf), axis=1)
        err = None
        for _ in range(4):
            palette = bc6h._metric(bc6h._decoded(endpoints(e0), endpoints(e1),
                                                 _W3[None, :, None], False), "log")
            index, err = bc6h._pick_texels(palette, target)
            e0, e1 = bc6h._least_squares(interp, weight * m, _W3[index] / 64.0, e0, e1)
        palette = bc6h._metric(bc6h._decoded(endpoints(e0), endpoints(e1),
                                             _W3[None, :, None], False), "log")
        err = bc6h._pick_texels(palette, target)[1]
        return (jnp.where(member[:, None], err, 0.0),
                bc6h._quantize(e0, False), bc6h._quantize(e1, False))

    def partition_error(subset):
        err0, w, x1 = fit_subset(subset == 0)
        err1, y, z = fit_subset(subset == 1)
        err = (err0 + err1).sum(axis=0)
        if quantize:
            deltas = jnp.stack([x1 - w, y - w, z - w])
            fits = jnp.all((deltas >= -16) & (deltas <= 15), axis=(0, 1))
            err = jnp.where(fits, err, jnp.inf)
        return err

    return jax.lax.map(partition_error, _PARTITIONS).min(axis=0)


def two_region_table(baked, n_blocks, seed):
    blocks, source = lighting_blocks(baked, n_blocks, seed + 2)
    mode11 = block_sq_error(bc6h.encode(blocks), blocks)
    mode11_refined = block_sq_error(bc6h.encode(blocks, refine_steps=16), blocks)
    mode11_plain = block_sq_error(bc6h.encode(blocks, refine_steps=0), blocks)
    x = jnp.asarray(blocks.transpose(2, 1, 0))
    bound = np.asarray(two_region_bound(x, quantize=False), np.float64)
    mode1 = np.asarray(two_region_bound(x, quantize=True), np.float64)
    n = blocks.size
    print(f"\n## Do two-region modes pay? {n_blocks} blocks from {source}")
    print("two-region: 32 partitions, 3-bit indices, LS endpoints; 'bound' unquantized, "
          "'mode-1 estimate' 10-bit endpoints within mode 1's delta range")
    print(f"mode-1 estimate feasible (some partition's deltas fit) for "
          f"{np.mean(np.isfinite(mode1)) * 100:.1f}% of blocks")
    print(f"{'encoding':44s} {'RMSLE':>9s} {'blocks better than mode 11':>27s}")
    for name, err in (("mode 11 (default: optax 4)", mode11), ("mode 11, no optax", mode11_plain),
                      ("mode 11 + optax 16", mode11_refined),
                      ("two-region bound (unquantized)", bound),
                      ("best of mode 11 / two-region bound", np.minimum(mode11, bound)),
                      ("best of mode 11 / mode-1 estimate", np.minimum(mode11, mode1))):
        print(f"{name:44s} {np.sqrt(err.sum() / n):9.5f} {np.mean(err < mode11) * 100:26.1f}%")


def block_sq_error(data: np.ndarray, blocks: np.ndarray) -> np.ndarray:
    """Per-block sum of squared log2(1+x) errors of encoded blocks, float64 (B,)."""
    decoded = bc6h.decode(data).astype(np.float32)
    return np.sum(bc.log_error(decoded, blocks) ** 2, axis=(1, 2))


# ---------------------------------------------------------------- sections

def speed_table(baked, n_blocks, repeats, seed):
    blocks, source = lighting_blocks(baked, n_blocks, seed)
    print(f"\n## Speed: {n_blocks} blocks from {source}; time per 750k-block texture")
    print(f"{'config':38s} {'RMSLE':>9s} {'s/run':>8s} {'s/750k':>8s}")
    configs = {"fast (iter=1, polish=0, optax=0)": dict(iterations=1, polish_rounds=0,
                                                         refine_steps=0),
               "iter=2, polish=2, optax=0": dict(refine_steps=0),
               "default (iter=2, polish=2, optax=4)": {},
               "iter=2, polish=2, optax=16": dict(refine_steps=16)}
    for name, kw in configs.items():
        t, data = median_time(lambda: bc6h.encode(blocks, **kw), repeats)
        err = bc.rmsle(bc6h.decode(data).astype(np.float32), blocks)
        print(f"{name:38s} {err:9.5f} {t:8.2f} {t * TEXTURE_BLOCKS / n_blocks:8.2f}")


def refine_and_reference_tables(baked, n_blocks, n_exhaustive, repeats, seed, grid, radius):
    blocks, source = lighting_blocks(baked, n_blocks, seed + 1)
    print(f"\n## Refinement: {n_blocks} blocks from {source}")
    closed_form = dict(iterations=2, polish_rounds=0, refine_steps=0)
    configs = {"axis candidates only": dict(iterations=0, polish_rounds=0, refine_steps=0),
               "closed form (axis + 2 LS refits)": closed_form}
    configs.update({f"closed form + optax {s} steps": dict(closed_form, refine_steps=s)
                    for s in (4, 16, 64)})
    configs["LS + polish, no optax"] = dict(refine_steps=0)
    configs.update({f"LS + polish + optax {s}{' (default)' if s == 4 else ''}":
                    dict(refine_steps=s) for s in (4, 16, 64)})
    results, seconds = {}, {}
    for name, kw in configs.items():
        seconds[name], results[name] = median_time(lambda: bc6h.encode(blocks, **kw), repeats)
    rmsle = {k: bc.rmsle(bc6h.decode(v).astype(np.float32), blocks) for k, v in results.items()}
    base = rmsle["closed form (axis + 2 LS refits)"]
    print(f"{'config':38s} {'RMSLE':>9s} {'gain vs CF':>10s} {'s/750k':>8s}")
    for name in configs:
        print(f"{name:38s} {rmsle[name]:9.5f} {100 * (base - rmsle[name]) / base:9.2f}% "
              f"{seconds[name] * TEXTURE_BLOCKS / n_blocks:8.2f}")

    sample = np.random.default_rng(seed).choice(n_blocks, n_exhaustive, replace=False)
    sub = blocks[sample]
    start = time.perf_counter()
    ref = exhaustive_reference(sub, [results[k][sample] for k in results], grid, radius)
    t_ref = time.perf_counter() - start
    ref_rmsle = np.sqrt(ref.sum() / sub.size)
    print(f"\n## Exhaustive mode-11 reference on {n_exhaustive} sampled blocks "
          f"({grid}^6 endpoint grid over each channel's [min-2, max+2] with every index "
          f"choice, then exhaustive coordinate descent ±{radius} from it and from every "
          f"encoder result above; {t_ref:.0f} s)")
    print(f"reference RMSLE {ref_rmsle:.5f}")
    print(f"{'config':38s} {'RMSLE':>9s} {'vs ref':>8s} {'gap closed':>10s}")
    cf = np.sqrt(block_sq_error(results["closed form (axis + 2 LS refits)"][sample], sub).sum()
                 / sub.size)
    for name, data in results.items():
        e = np.sqrt(block_sq_error(data[sample], sub).sum() / sub.size)
        closed = (cf - e) / (cf - ref_rmsle) if cf > ref_rmsle else float("nan")
        print(f"{name:38s} {e:9.5f} {100 * (e / ref_rmsle - 1):7.2f}% {100 * closed:9.1f}%")


def direction_table(baked, seed):
    images, source = direction_images(baked, seed)
    print(f"\n## Direction maps: {source}")
    print("angles over non-zero vectors (decoded renormalized); components over all texels")
    print(f"{'format':8s} {'DXGI':>4s} {'mean deg':>9s} {'p99 deg':>8s} {'max deg':>8s} "
          f"{'comp RMS':>9s} {'comp max':>9s} {'s/Mtexel':>9s}")
    for fmt in bc.DIRECTION_FORMATS:
        angles, diffs, secs, texels = [], [], 0.0, 0
        for image in images:
            start = time.perf_counter()
            enc = bc.encode_texture(image, "direction", direction_format=fmt)
            secs += time.perf_counter() - start
            texels += image.shape[0] * image.shape[1]
            dec = bc.decode_texture(enc).reshape(-1, 3).astype(np.float64)
            ref = image.reshape(-1, 3).astype(np.float64)
            diffs.append(dec - ref)
            lit = np.linalg.norm(ref, axis=1) > 0.5
            d = dec[lit] / np.maximum(np.linalg.norm(dec[lit], axis=1, keepdims=True), 1e-12)
            cos = np.clip(np.sum(d * ref[lit], axis=1) / np.linalg.norm(ref[lit], axis=1), -1, 1)
            angles.append(np.degrees(np.arccos(cos)))
        a, d = np.concatenate(angles), np.concatenate(diffs)
        print(f"{fmt:8s} {bc.DIRECTION_FORMATS[fmt]:4d} {a.mean():9.3f} "
              f"{np.percentile(a, 99):8.3f} {a.max():8.2f} {np.sqrt(np.mean(d ** 2)):9.5f} "
              f"{np.abs(d).max():9.4f} {secs / texels * 1e6:9.2f}")
    print("(first run of each format includes JIT compilation in s/Mtexel)")


def reference_table(baked, side, n_blocks, grid, radius, seed):
    """The best preset against a far wider search on sampled blocks of the compare data."""
    rng = np.random.default_rng(seed)
    pools = []
    for title, textures in compare_textures(baked, side, seed).items():
        pool = np.concatenate([bc.image_to_blocks(image) for _, image, _ in textures])
        pool = pool[pool.max(axis=(1, 2)) > 0]
        pools.append((title.split(":")[0], pool[rng.choice(len(pool), n_blocks, replace=False)]))
    wide = dict(modes=tuple(range(1, 15)), partitions=32, rounds=4, refits=3, iterations=4,
                polish_rounds=4, refine_steps=64)
    print(f"\n## 'best' against a wider search on {n_blocks} sampled blocks per data set")
    print("reference per block: the lower of (every mode, all 32 partitions, 4 refit rounds, "
          f"optax 64) and the exhaustive mode-11 search ({grid}^6 grid + descent ±{radius})")
    print(f"{'data':12s} {'best RMSLE':>11s} {'ref RMSLE':>10s} {'above ref':>10s} "
          f"{'blocks worse':>13s}")
    for name, blocks in pools:
        best = encode_blocks(blocks, "best")
        err_best = block_sq_error(best, blocks)
        err_wide = block_sq_error(bc6h_modes.encode(blocks, **wide), blocks)
        err_11 = exhaustive_reference(blocks, [], grid, radius)
        ref = np.minimum(np.minimum(err_wide, err_11), err_best)
        r_best, r_ref = (np.sqrt(e.sum() / blocks.size) for e in (err_best, ref))
        print(f"{name:12s} {r_best:11.5f} {r_ref:10.5f} {100 * (r_best / r_ref - 1):9.2f}% "
              f"{100 * np.mean(err_best > ref * (1 + 1e-6)):12.1f}%")


SECTIONS = ("compare", "stages", "reference", "speed", "refine", "two-region", "direction")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--baked", help="baked.npz to take real blocks from (default: synthetic)")
    source.add_argument("--monastery", type=int, metavar="SIZE",
                        help="take them from the monastery bake of this size in the benchmark data")
    parser.add_argument("--sections", nargs="+", default=("compare",), choices=SECTIONS,
                        help="sections to run (default: compare)")
    parser.add_argument("--side", type=int, default=512,
                        help="side of the synthetic images of the compare section (default 512)")
    parser.add_argument("--presets", nargs="+", default=tuple(PRESETS), choices=tuple(PRESETS),
                        help="jaxlm presets to compare (default: all)")
    parser.add_argument("--profiles", nargs="+", default=ISPC_PROFILES, choices=ISPC_PROFILES,
                        help="ISPC profiles to compare (default: all)")
    parser.add_argument("--reference-blocks", type=int, default=256,
                        help="sampled blocks per data set of the reference section")
    parser.add_argument("--speed-blocks", type=int, default=TEXTURE_BLOCKS,
                        help="blocks for the speed table (default: one 12 M-texel texture)")
    parser.add_argument("--blocks", type=int, default=16384, help="blocks for the refinement table")
    parser.add_argument("--exhaustive", type=int, default=200,
                        help="blocks for the exhaustive reference")
    parser.add_argument("--grid", type=int, default=8, help="grid values per channel (grid^6 pairs)")
    parser.add_argument("--radius", type=int, default=4, help="coordinate descent move range")
    parser.add_argument("--two-region-blocks", type=int, default=4096,
                        help="blocks for the two-region estimate")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per config (median)")
    parser.add_argument("--seed", type=int, default=0, help="sampling seed")
    args = parser.parse_args()
    print(f"jax {jax.__version__}, devices {jax.devices()}, {os.cpu_count()} CPUs, "
          f"load average {os.getloadavg()[0]:.2f}")
    path = args.baked or (monastery_bake(args.monastery) if args.monastery else None)
    baked = Baked.load(path) if path else None
    if "compare" in args.sections:
        compare_table(baked, args.side, args.presets, args.profiles, args.seed)
    if "stages" in args.sections:
        stages_table(baked, args.side, args.presets, args.repeats, args.seed)
    if "reference" in args.sections:
        reference_table(baked, args.side, args.reference_blocks, args.grid, args.radius,
                        args.seed)
    if "speed" in args.sections:
        speed_table(baked, args.speed_blocks, args.repeats, args.seed)
    if "refine" in args.sections:
        refine_and_reference_tables(baked, args.blocks, args.exhaustive, args.repeats,
                                    args.seed, args.grid, args.radius)
    if "two-region" in args.sections:
        two_region_table(baked, args.two_region_blocks, args.seed)
    if "direction" in args.sections:
        direction_table(baked, args.seed)
    print(f"load average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
