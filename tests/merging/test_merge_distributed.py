"""`jaxlm merge` as 2 jax.distributed processes x 2 CPU devices gives the bytes of a 1-process run
(computed in the test process, on its own devices: the result does not depend on their count)."""

import json
import os
import socket
import subprocess
import sys

import numpy as np
import pytest

from jaxlm.cli import main
from jaxlm.contracts.files import save_npz
from jaxlm.merging import merge_file
from jaxlm.merging.synthetic import lightmap_texels


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def merge_cmd(baked, out, *extra):
    return [sys.executable, "-m", "jaxlm", "merge", str(baked), "-o", str(out), "--seed", "3",
            "--max-cluster-size", "1000", *extra]


@pytest.mark.slow  # three JAX processes compile the kernels: 10-25 s
def test_two_processes_give_the_bytes_of_one(tmp_path):
    texels = lightmap_texels(3000, seed=11, chart_texels=500)
    baked = tmp_path / "baked.npz"
    save_npz(baked, dict(texels=texels, texel_xy=np.zeros((len(texels), 2), np.int32),
                         atlas_size=np.array([64, 64], np.int32)))
    env = dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS="--xla_force_host_platform_device_count=2")
    coordinator = f"127.0.0.1:{free_port()}"
    procs = [subprocess.Popen(merge_cmd(baked, tmp_path / f"two_{i}.npz", "--coordinator", coordinator,
                                        "--num-processes", "2", "--process-id", str(i)),
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for i in range(2)]
    one = merge_file(str(baked), str(tmp_path / "one.npz"), seed=3, max_cluster_size=1000, progress=False)
    outputs = [p.communicate(timeout=300) for p in procs]
    for p, (out, err) in zip(procs, outputs):
        assert p.returncode == 0, err[-3000:]
    assert "wrote" in outputs[0][0] and "wrote" not in outputs[1][0]  # process 0 prints and writes
    assert not (tmp_path / "two_1.npz").exists()  # process 1 writes nothing
    assert one.stats["processes"] == 1
    with np.load(tmp_path / "one.npz") as one, np.load(tmp_path / "two_0.npz") as two:
        assert one["group"].tobytes() == two["group"].tobytes()
        assert one["merged"].tobytes() == two["merged"].tobytes()
        assert json.loads(str(two["stats_json"]))["processes"] == 2
        assert len(one["merged"]) < len(texels)  # something merged


@pytest.mark.parametrize("extra, message", [
    (["--num-processes", "2"], "need a coordinator"),
    (["--coordinator", "localhost", "--num-processes", "2"], "HOST:PORT"),
    (["--coordinator", "127.0.0.1:1", "--num-processes", "2", "--process-id", "2"], "process_id"),
    (["--num-processes", "0"], "num_processes"),
])
def test_bad_process_options(tmp_path, capsys, extra, message):
    baked = tmp_path / "b.npz"
    save_npz(baked, dict(texels=np.ones((4, 30), np.float32), texel_xy=np.zeros((4, 2), np.int32),
                         atlas_size=np.array([4, 4], np.int32)))
    assert main(["merge", str(baked), "-o", str(tmp_path / "m.npz"), *extra]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "m.npz").exists()
