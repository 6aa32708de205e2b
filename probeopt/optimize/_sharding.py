"""Splitting the environment rows of a prepared loss across devices."""

import equinox as eqx
import jax
import numpy as np

from ..model import AbstractPrepared

#: The mesh axis the environment rows are split along.
AXIS = "envs"


def device_count() -> int:
    """The number of devices (all hosts) that the environment rows are split across."""
    return jax.device_count()


def shard_rows(prepared: AbstractPrepared) -> AbstractPrepared:
    """Place each per-row array of `prepared` with a `NamedSharding` over a 1-D mesh of every
    device, split along its row axis (the leading one, or the last of the node-major rows); the
    rest stays replicated. A no-op on one
    device. The rows must already be padded to a multiple of the device count (`pad_to`).

    Each process holds the full arrays (every host draws the same samples from the same key), so
    `make_array_from_callback` hands each device its own slice, on one host or many (after
    `jax.distributed.initialize()`)."""
    devices = jax.devices()
    if len(devices) == 1:
        return prepared
    mesh = jax.sharding.Mesh(np.asarray(devices), (AXIS,))

    def put(x, axis):
        host = np.asarray(x)
        spec = [None] * host.ndim
        spec[axis] = AXIS
        sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec(*spec))
        return jax.make_array_from_callback(host.shape, sharding, lambda index: host[index])

    prepared = eqx.tree_at(lambda p: p.row_arrays(), prepared, replace_fn=lambda x: put(x, 0))
    return eqx.tree_at(lambda p: p.node_arrays(), prepared, replace_fn=lambda x: put(x, 1))
