"""The JAX devices the merge spreads its work over: one host's, or every process's with jax.distributed.

The sharded stages (kmeans labelling and the bucket rounds' kernels) run on a 1-D mesh
over `jax.devices()`, which after `initialize` holds the devices of all processes. Every
process runs the same host code on the same input (each one reads it), puts its own
shards of each call's host buffers on its devices, and gets every call's result back
replicated, so all processes take the same decisions and process 0 alone writes.

The host stages (kmeans fit, hashing, sorting, validation) are replicated: processes must
run the same jaxlm, jax and numpy on the same kind of CPU so that they agree bit for bit.
On the CPU, collectives between processes go through gloo (jax's default for CPU).
"""

from __future__ import annotations

import socket
import time

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from jaxlm.contracts.errors import JaxlmError

DEFAULT_TIMEOUT_S = 60   # joining a jax.distributed cluster


def initialize(coordinator: str | None, num_processes: int = 1, process_id: int = 0,
               timeout_s: int = DEFAULT_TIMEOUT_S) -> None:
    """Join a jax.distributed cluster of num_processes processes, coordinated at HOST:PORT.

    Does nothing for one process without a coordinator. Must run before any JAX
    computation in this process; raises JaxlmError for impossible options or a failed join.
    A process other than 0 first waits up to timeout_s for the coordinator's port to
    answer (JAX itself would abort the whole process on a timeout, with no clear message);
    the timeout is also JAX's for the whole join.
    """
    num_processes, process_id = int(num_processes), int(process_id)
    if num_processes < 1:
        raise JaxlmError(f"num_processes must be >= 1, got {num_processes}")
    if not 0 <= process_id < num_processes:
        raise JaxlmError(f"process_id must lie in [0, {num_processes}), got {process_id}")
    if coordinator is None:
        if num_processes > 1:
            raise JaxlmError(f"{num_processes} processes need a coordinator address HOST:PORT")
        return
    host, _, port = coordinator.rpartition(":")
    if not host or not port.isdigit():
        raise JaxlmError(f"coordinator must be HOST:PORT, got '{coordinator}'")
    if timeout_s < 1:
        raise JaxlmError(f"coordinator timeout must be at least 1 s, got {timeout_s}")
    if process_id != 0:
        _wait_for_port(host, int(port), timeout_s)
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    try:
        jax.distributed.initialize(coordinator, num_processes, process_id, initialization_timeout=int(timeout_s))
    except (RuntimeError, ValueError) as e:  # e.g. JAX already in use, coordinator unreachable
        raise JaxlmError(f"jax.distributed.initialize({coordinator}, {num_processes}, {process_id}) failed: {e}") from e


def _wait_for_port(host: str, port: int, timeout_s: float) -> None:
    """Return once HOST:PORT accepts a TCP connection; JaxlmError after timeout_s."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            with socket.create_connection((host, port), timeout=1.0):
                return
        except OSError as e:
            if time.monotonic() >= deadline:
                raise JaxlmError(f"coordinator {host}:{port} did not answer within {timeout_s:g} s ({e.strerror or e}); "
                                 "start process 0 first, or check the address") from None
            time.sleep(0.2)


def is_writer() -> bool:
    """Whether this process writes the outputs (process 0; the only one without jax.distributed)."""
    return jax.process_index() == 0


def mesh() -> Mesh:
    """1-D mesh 'd' over the devices of all processes."""
    return Mesh(np.array(jax.devices()), ("d",))


def by_rows(the_mesh: Mesh) -> NamedSharding:
    """Rows split over the mesh's devices."""
    return NamedSharding(the_mesh, P("d"))


def replicated(the_mesh: Mesh) -> NamedSharding:
    """A full copy on every device (of every process): what host code reads back."""
    return NamedSharding(the_mesh, P())


def put(host: np.ndarray, sharding: NamedSharding) -> jax.Array:
    """host (the same array in every process) as a global array; each process sends its own shards."""
    return jax.device_put(host, sharding)
