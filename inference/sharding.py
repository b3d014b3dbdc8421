"""Sharding the batch axis of sweeps over all devices (``jax.sharding``).

:func:`shard_batch` places every leaf of a batched pytree on a one-axis
:class:`~jax.sharding.Mesh` of ``jax.devices()`` named ``"batch"``, split along its leading
axis (``NamedSharding(mesh, PartitionSpec("batch"))``); a ``jit``-ed ``vmap`` then runs each
device's share of the batch there (GSPMD), and :func:`gather` brings the result back as numpy.
The members of a batch are independent solves, so a sharded sweep gives the same numbers as an
unsharded one (tested with ``XLA_FLAGS=--xla_force_host_platform_device_count=4``).

Multi-host use: call ``jax.distributed.initialize()`` (coordinator address, number of
processes and process id, or the cluster's auto-detection) in every process *before* any other
JAX call, run the same script in every process with the same sweep, and ``jax.devices()`` then
lists the devices of all hosts. The arrays are built with ``jax.make_array_from_callback``, so
each process supplies only the shards its own devices hold, and :func:`gather` uses
``multihost_utils.process_allgather`` so every process receives the whole result (write the
output files from process 0 only). The batch length per call (the chunk) is rounded up to a
multiple of the global device count by :func:`inference.forward.cold_chunk`.
"""

from __future__ import annotations

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec


__all__ = ["batch_sharding", "shard_batch", "gather"]


def batch_sharding(devices=None) -> NamedSharding:
    """``NamedSharding`` splitting the leading axis over ``devices`` (default: all)."""
    devices = jax.devices() if devices is None else list(devices)
    mesh = Mesh(np.asarray(devices), ("batch",))
    return NamedSharding(mesh, PartitionSpec("batch"))


def shard_batch(tree, devices=None):
    """Every leaf of ``tree`` as a global array sharded along its leading axis.

    The leading axis must be a multiple of the number of devices; with one device this is a
    plain ``device_put``.
    """
    sh = batch_sharding(devices)
    nd = sh.mesh.devices.size

    def put(x):
        x = np.asarray(x)
        if x.shape[0] % nd:
            raise ValueError(f"batch of {x.shape[0]} is not a multiple of {nd} devices")
        return jax.make_array_from_callback(x.shape, sh, lambda idx: x[idx])

    return jax.tree.map(put, tree)


def gather(tree):
    """Every leaf of ``tree`` as a numpy array on this host (all-gathered across processes)."""
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        tree = multihost_utils.process_allgather(tree, tiled=True)
    return jax.tree.map(np.asarray, tree)
