"""jaxlm: bake lightmaps, merge similar texels, pack them into BC6H blocks.

The whole pipeline from Python (each step is also a `jaxlm` command):

    import jaxlm
    scene = jaxlm.load_scene("cornell")             # a scene .json, a mesh file or a built-in
    baked = jaxlm.bake(scene, resolution=64)        # -> jaxlm.Baked (baked.npz: baked.save(path))
    merged = jaxlm.merge(baked)                     # -> jaxlm.Merged (merged.npz)
    optimized = jaxlm.optimize(baked)               # -> jaxlm.Optimized, in memory
    optimized.save("out/cornell")                   # OUT/: DDS textures, optimized.npz, report.json
    assert jaxlm.verify(baked, "out/cornell") == []
    image = jaxlm.render(baked, optimized=optimized)   # uint8 (H, W, 3)

Names load on first use, so `import jaxlm` stays light and JAX starts only when needed
(`jaxlm merge --coordinator` must start jax.distributed before anything uses JAX).
"""

import importlib

__version__ = "0.1.0"

# public name -> module that defines it
_API = {
    "load_scene": "jaxlm.baker.scene",
    "bake": "jaxlm.baker.bake",
    "merge": "jaxlm.merging",
    "optimize": "jaxlm.pipeline",
    "verify": "jaxlm.verification",
    "render": "jaxlm.rendering",
    "export": "jaxlm.exporting",
    "view": "jaxlm.viewer",
    "encode": "jaxlm.bc.encoding",
    "Baked": "jaxlm.contracts.baked",
    "Merged": "jaxlm.contracts.merged",
    "Optimized": "jaxlm.contracts.optimized",
    "JaxlmError": "jaxlm.contracts.errors",
}
__all__ = sorted(_API)


def __getattr__(name: str):
    if name not in _API:
        raise AttributeError(f"module 'jaxlm' has no attribute {name!r}")
    value = getattr(importlib.import_module(_API[name]), name)
    globals()[name] = value   # later lookups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API))
