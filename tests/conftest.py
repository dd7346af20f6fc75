"""Physics tests run in float64.

``ASTEROID_GNC_TEST_CACHE=DIR`` keeps compiled XLA programs in a persistent cache shared by the test
processes (pytest-xdist workers and the CLI subprocesses some tests start): many tests build the same
simulator or learner, so a warm cache makes a rerun ~3x faster. It is off by default: with this jaxlib,
reading a cached pmapped Monte Carlo program back has ended a test process with SIGSEGV (inside
``compilation_cache.get_executable_and_time``, in the recipe test).
"""

import os

import jax

_cache = os.environ.get("ASTEROID_GNC_TEST_CACHE")
if _cache:
    jax.config.update("jax_compilation_cache_dir", _cache)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)

import asteroid_gnc  # noqa: E402

asteroid_gnc.enable_x64()
