"""The fast merge gives the same bytes on 1 and on 4 (simulated CPU) JAX devices."""

import hashlib
import os
import subprocess
import sys

SCRIPT = """
import hashlib, jax, numpy as np
from jaxlm.merging import merge
from jaxlm.merging.synthetic import lightmap_texels
texels = lightmap_texels(6000, seed=11, chart_texels=700)
r = merge(texels, method="fast", seed=3, max_cluster_size=2000, progress=False)
print(len(jax.devices()), hashlib.sha256(r.group.tobytes() + r.merged.tobytes()).hexdigest(), r.stats["M"])
"""


def run_with_devices(n: int) -> list[str]:
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={n}", JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    return out.stdout.split()


def test_same_result_on_1_and_4_devices():
    one, four = run_with_devices(1), run_with_devices(4)
    assert one[0] == "1" and four[0] == "4"
    assert one[1:] == four[1:]
    assert int(one[2]) < 6000  # something merged
