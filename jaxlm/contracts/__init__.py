"""The bottom layer: what every stage agrees on, importing nothing else of jaxlm.

channels (the 30-channel texel layout), errors (JaxlmError), files (atomic writes, npz
reads), dds (BC textures and their files), arrays (unit rows, nearest covered texel),
stages (timed named stages), and the file contracts as dataclasses: baked (Baked),
merged (Merged), optimized (Optimized).
"""
