"""Bounding the compiled code a long-lived process holds.

XLA:CPU maps every compiled kernel into its own memory regions (about three per kernel: code, read-only
data, writable data), and JAX's jit caches keep each compiled program for as long as its function lives.
Linux caps a process at ``vm.max_map_count`` regions (65,530 by default); past the cap the next
compilation or executable load fails inside XLA and the process dies with SIGSEGV, not with a Python
error. A process that builds many simulators, learners or Monte Carlo runs in turn (a test session, a
report of many cases, a recipe of several stages) therefore clears the caches when it nears the cap:
:func:`release_if_crowded`.
"""

from __future__ import annotations

import gc

import jax


def mapped_regions() -> int | None:
    """Number of memory regions this process has mapped (lines of ``/proc/self/maps``); None where
    the platform has no such file."""
    try:
        with open("/proc/self/maps", "rb") as f:
            return sum(1 for _ in f)
    except OSError:
        return None


def region_cap() -> int | None:
    """The kernel's cap on a process's mapped regions (``/proc/sys/vm/max_map_count``); None where
    unknown."""
    try:
        with open("/proc/sys/vm/max_map_count") as f:
            return int(f.read().split()[0])
    except (OSError, ValueError, IndexError):
        return None


_after_last_clear = 0  # regions mapped right after the last clear (what clearing cannot free)


def release_if_crowded(fraction: float = 1 / 3) -> bool:
    """Clear JAX's jit caches (``jax.clear_caches``: every compiled program is unmapped, later calls
    recompile) when this process holds more than ``fraction`` of its region cap, and at least half
    that many more than right after the last clear (regions held by live objects are not freed by a
    clear: without this margin every call would clear again). Returns whether it cleared. Does
    nothing where the cap or the count is unknown."""
    global _after_last_clear
    n, cap = mapped_regions(), region_cap()
    if n is None or cap is None or n <= fraction * cap or n - _after_last_clear <= 0.5 * fraction * cap:
        return False
    jax.clear_caches()
    gc.collect()
    _after_last_clear = mapped_regions() or 0
    return True
