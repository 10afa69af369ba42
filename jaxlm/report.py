"""One self-contained HTML page about a `jaxlm optimize` output (the study's statistic.html).

The page leads with the resident bytes (payload plus indirection, with hq and lq resident and
with one config, against the identity layout), then shows report.json's numbers as tables,
histograms (matplotlib, Agg, no pyplot
state) of the merge groups and of the per-texel error after decoding, and the before/after
and diff renders. Images are embedded as base64 PNG: the page needs no other file.
"""

from __future__ import annotations

import base64
import html
import io
import json
import os
from pathlib import Path

import numpy as np

from jaxlm.contracts.baked import NOISE_MAPS, Baked
from jaxlm.contracts.channels import LIGHTING, texture_columns
from jaxlm.contracts.errors import JaxlmError
from jaxlm.contracts.files import atomic_path
from jaxlm.contracts.optimized import Optimized
from jaxlm.pipeline import balance_summary, bytes_summary
from jaxlm.rendering import Camera, changed_mask, png_bytes, render_all, shade
from jaxlm.rendering.compare import lighting_map
from jaxlm.studies.view_error import log_difference

BAKED_KEYS = ("baked", "baked_path", "input")  # where report.json may record its input


def baked_path_of(report: dict, out_dir: str | os.PathLike) -> Path | None:
    """The baked.npz recorded in report.json (relative paths from OUT's parent), if any."""
    for key in BAKED_KEYS:
        if isinstance(report.get(key), str):
            path = Path(report[key])
            return path if path.is_absolute() or path.exists() else Path(out_dir).parent / path
    return None


# ----------------------------------------------------------------------------- statistics
def decoded_errors(baked: Baked, optimized: Optimized, chunk: int = 1 << 21) -> dict[str, np.ndarray]:
    """Per lighting texture (LIGHTING, the BC6H UF16 ones), the per-texel error (float32 (N,))
    of the decoded optimized texture against the original texels: max over RGB of
    |log2(d+1) − log2(x+1)| (negatives as 0, as UF16 stores them). One texture at a time."""
    texels, xy = baked.texels, optimized.remap_xy
    errors = {}
    for texture in LIGHTING:
        image = lighting_map(optimized, texture)
        columns = texture_columns(texture)
        error = np.empty(len(texels), np.float32)
        for a in range(0, len(texels), chunk):
            b = min(a + chunk, len(texels))
            error[a:b] = log_difference(image[xy[a:b, 1], xy[a:b, 0]], texels[a:b, columns])
        errors[texture] = error
    return errors


# ----------------------------------------------------------------------------- figures
def figure_png(fig) -> bytes:
    """A matplotlib Figure rendered to PNG bytes with the Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100, bbox_inches="tight")
    return buffer.getvalue()


def group_size_shares(group: np.ndarray) -> tuple[list[str], np.ndarray]:
    """Share (float64, %) of the texels in groups of size 1, 2–3, 4–7, … and those labels.

    group: int (N,), N > 0. A group of size s falls in bin k with 2^k <= s < 2^(k+1)."""
    sizes = np.bincount(group)
    sizes = sizes[sizes > 0]
    texels = np.bincount(np.floor(np.log2(sizes)).astype(int), weights=sizes)
    labels = [str(2 ** k) if k == 0 else f"{2 ** k}–{2 ** (k + 1) - 1}" for k in range(len(texels))]
    return labels, 100 * texels / len(group)


def group_size_histogram(group: np.ndarray) -> bytes:
    """PNG: `group_size_shares` as bars."""
    from matplotlib.figure import Figure

    labels, shares = group_size_shares(group)
    fig = Figure(figsize=(5.5, 3.2))
    ax = fig.add_subplot()
    ax.bar(range(len(shares)), shares, color="#4878a8")
    ax.set_xticks(range(len(shares)), labels, rotation=45 if len(shares) > 8 else 0, fontsize=8)
    ax.set_xlabel("group size (texels)")
    ax.set_ylabel("% of texels")
    ax.set_title(f"{len(group):,} texels → {len(np.unique(group)):,} groups")
    return figure_png(fig)


def error_histogram(errors: dict[str, np.ndarray]) -> bytes:
    """PNG: the distribution of per-texel log2(x+1) error, one line per lighting texture."""
    from matplotlib.figure import Figure

    top = max((float(e.max()) for e in errors.values() if len(e)), default=0.0)
    bins = np.linspace(0, max(top, 1e-6), 61)
    fig = Figure(figsize=(5.5, 3.2))
    ax = fig.add_subplot()
    for name, error in errors.items():
        counts, _ = np.histogram(error, bins=bins)
        ax.step(bins[:-1], np.maximum(counts, 0.5), where="post", label=name, linewidth=1)
    ax.set_yscale("log")
    ax.set_ylim(bottom=0.8)
    ax.set_xlabel("|log2(decoded+1) − log2(original+1)|, max over RGB")
    ax.set_ylabel("texels")
    ax.legend(fontsize=7, ncol=2)
    return figure_png(fig)


def cell_statistics_histograms(baked: Baked) -> bytes:
    """PNG: the study's four 4×4-cell statistics of the baked lighting (jaxlm.studies.cells)."""
    from matplotlib.figure import Figure

    from jaxlm.studies.cells import lighting_cell_statistics, plot_cell_statistics

    cells, stats = lighting_cell_statistics(baked)
    fig = Figure(figsize=(16, 3.2))
    plot_cell_statistics(fig.subplots(1, 4), stats, cells, "baked")
    fig.tight_layout()
    return figure_png(fig)


# ----------------------------------------------------------------------------- HTML
def _img(png: bytes, alt: str) -> str:
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{base64.b64encode(png).decode()}">'


def _fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (dict, list)):
        return html.escape(json.dumps(value))
    return html.escape(str(value))


def _scalar(value) -> bool:
    """Scalars and short lists of scalars (e.g. an atlas size) fit one table cell."""
    if isinstance(value, list):
        return len(value) <= 4 and all(_scalar(v) and not isinstance(v, list) for v in value)
    return value is None or isinstance(value, (bool, int, float, str))


def json_tables(report: dict) -> str:
    """report.json as HTML tables: top-level scalars in one table; each dict of scalars in
    a two-column table; each dict of dicts (e.g. per texture) in a table with a row per key."""
    parts = []
    scalars = {k: v for k, v in report.items() if _scalar(v)}
    if scalars:
        parts.append(_table("Numbers", ["", "value"], [[k, v] for k, v in scalars.items()]))
    for key, value in report.items():
        if _scalar(value) or value in ({}, []):
            continue
        if isinstance(value, dict) and all(isinstance(v, dict) for v in value.values()):
            columns = list(dict.fromkeys(c for v in value.values() for c in v))
            parts.append(_table(key, ["", *columns],
                                [[k, *(v.get(c, "") for c in columns)] for k, v in value.items()]))
        elif isinstance(value, dict):
            parts.append(_table(key, ["", "value"], [[k, v] for k, v in value.items()]))
        elif isinstance(value, list):
            parts.append(f"<h3>{html.escape(key)}</h3><pre>{_fmt(value)}</pre>")
    return "\n".join(parts)


def choice_table(report: dict) -> str:
    """report.json "choice" (layout auto) as a table, a row per candidate; "" without one."""
    choice = report.get("choice")
    if not isinstance(choice, dict):
        return ""
    key = f"total_{choice['resident']}"
    columns = [key, "vs_identity", "fits", "encoded", "shaded_dlog2", "mean_rmsle_lighting",
               "worst_rmsle_lighting", "worst_map_lighting", "chosen"]
    head = (f"Choice: {choice['chosen']} ({choice['rule']}; resident: {choice['resident']}, "
            f"byte limit {choice['limit_bytes']}, bound {choice['bound']})")
    return _table(head, ["candidate", *columns], [[c["name"], *(c.get(k, "") for k in columns)]
                                                  for c in choice["candidates"]])


def _table(title: str, header: list, rows: list[list]) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{_fmt(c)}</td>" for c in row) + "</tr>" for row in rows)
    return f"<h3>{html.escape(title)}</h3><table><tr>{head}</tr>{body}</table>"


# ----------------------------------------------------------------------------- bake noise
def noise_section(baked: Baked) -> str:
    """HTML: the bake's estimated noise per colour map (baked.npz `noise`): median and p90
    relative standard error before and after denoising and the share kept as sampled; a line
    saying it is absent when the bake recorded none."""
    if baked.noise is None:
        return ("<h2>Bake noise</h2><p>baked.npz records no noise estimate (the denoiser did not "
                "run, or the file predates it).</p>")
    percent = lambda x: "–" if np.isnan(x) else f"{100 * x:.2f}%"
    rows = [[name, *(percent(x) for x in row[:4]), "–" if np.isnan(row[4]) else f"{100 * row[4]:.0f}%"]
            for name, row in zip(NOISE_MAPS, baked.noise.astype(np.float64))]
    return ("<h2>Bake noise</h2><p>Relative standard error of each map's sampled light, over its "
            "lit texels, as the bake estimated it from its independent rounds; after denoising, as "
            "carried through the smoothing and its clamps (maps kept as sampled keep theirs).</p>"
            + _table("estimated noise per map", ["map", "before median", "before p90", "after median",
                                                 "after p90", "kept as sampled"], rows))


STYLE = """body{font-family:sans-serif;margin:2em;max-width:1200px;color:#222}
table{border-collapse:collapse;margin-bottom:1em;font-size:90%}
td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}th{background:#eee}
td:first-child{text-align:left}figure{display:inline-block;margin:0 1em 1em 0}
figcaption{font-size:85%;color:#555;max-width:640px}img{max-width:100%}"""


def build_report(optimized: Optimized, baked: Baked | None = None, *,
                 camera: Camera | None = None, size: tuple[int, int] = (384, 384),
                 config: str = "hq", diff_tol: float = 0.02) -> str:
    """The HTML page (str) of a `jaxlm optimize` output, titled with where it was loaded
    from. Without `baked`, the renders and the error histogram (which need the original
    texels and mesh) are left out and the page says so."""
    if not diff_tol >= 0:
        raise JaxlmError(f"diff tolerance {diff_tol} must be >= 0")
    if baked is not None:
        optimized.check_baked(baked)   # before any work: an output of another bake is one error
    sizes = optimized.report.get("bytes")
    headline = (f"<p><b>Resident bytes:</b> {html.escape(bytes_summary(sizes))}.</p>"
                if isinstance(sizes, dict) and "total_vs_identity_one" in sizes else "")
    if "worst_map_lighting" in optimized.report:
        headline += f"<p><b>Per map:</b> {html.escape(balance_summary(optimized.report))}.</p>"
    sections = [f"<h2>Numbers (report.json)</h2>{headline}{choice_table(optimized.report)}"
                f"{json_tables(optimized.report)}",
                "<h2>Histograms</h2>",
                _figure(group_size_histogram(optimized.group), "Group sizes of the merge: "
                        "texels per group size (a texel alone is a group of 1).")]
    if baked is None:
        sections.append("<p><b>No baked.npz given</b> (report.json records none and --baked was "
                        "not passed): the error histogram and the renders are left out.</p>")
    else:
        sections.insert(1, noise_section(baked))
        sections.append(_figure(error_histogram(decoded_errors(baked, optimized)),
                                "Per-texel error of each decoded lighting texture against the "
                                "original texels, in log2(x+1) (the RMSLE space)."))
        sections.append(_figure(cell_statistics_histograms(baked),
                                "The baked lighting over 4×4 atlas cells (the study's Figs. 4–7; "
                                "cells of several, not all equal texels)."))
        renders = render_all(baked, optimized=optimized, camera=camera, size=size, config=config)
        sections += [f"<h2>Only-lighting renders ({html.escape(config)})</h2>",
                     _figure(png_bytes(renders.original), "Before: the original texels."),
                     _figure(png_bytes(renders.optimized), "After: the decoded optimized textures "
                             "(same exposure)."),
                     _figure(png_bytes(renders.diff), f"Merged texels in red (group size > 1): "
                             f"{100 * renders.changed_fraction:.1f}% of the visible pixels.")]
        changed = changed_mask(renders.lit_original, renders.lit_decoded, diff_tol)
        sections.append(_figure(png_bytes(shade(renders.view, renders.lit_original,
                                                renders.exposure, changed)),
                                f"Red: the decoded lighting differs from the original by more than "
                                f"{100 * diff_tol:g}% (merge and BC6H together): "
                                f"{100 * changed.mean():.1f}% of the visible pixels."))
    title = f"jaxlm report: {html.escape(optimized.source)}"
    return (f"<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>{title}</title>"
            f"<style>{STYLE}</style></head><body><h1>{title}</h1>\n" + "\n".join(sections)
            + "\n</body></html>\n")


def _figure(png: bytes, caption: str) -> str:
    return f"<figure>{_img(png, caption)}<figcaption>{html.escape(caption)}</figcaption></figure>"


def write_report(out_dir: str | os.PathLike, output: str | os.PathLike,
                 baked_path: str | os.PathLike | None = None, **options) -> Path | None:
    """Build the page for `out_dir` and write it atomically to `output`.

    baked_path: the baked.npz; default the one report.json records. Returns the baked path used.
    """
    optimized = Optimized.load(out_dir)
    path = Path(baked_path) if baked_path is not None else baked_path_of(optimized.report, out_dir)
    baked = Baked.load(path) if path is not None else None
    page = build_report(optimized, baked, **options)
    with atomic_path(output) as tmp:
        tmp.write_text(page, encoding="utf-8")
    return path
