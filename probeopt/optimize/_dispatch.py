"""Synchronous dispatch on the CPU: the optimiser's solve calls back to Python at every step.

The solve is one compiled loop (`optx.minimise`) that reports each step to the host through
`jax.debug.callback`. JAX's CPU client, when it dispatches programs asynchronously (its
default), can hang such a program for good: every thread waits and none runs
(jax-ml/jax#25861, open; seen here in about one design run in three on 2 cores). Running CPU
programs inline removes the hang and costs nothing measurable for programs this large.

The setting is read once, when JAX creates its CPU client, so it must come before the first
computation: importing `probeopt.optimize` applies it, and the command line applies it first
thing. A process that ran JAX computations before importing probeopt keeps the client it has.
"""

import jax


def synchronous_cpu_dispatch() -> None:
    """Ask JAX to run CPU programs inline (``jax_cpu_enable_async_dispatch = False``); no effect
    once the CPU client exists."""
    jax.config.update("jax_cpu_enable_async_dispatch", False)
