"""Bounding the compiled code a process holds (asteroid_gnc.compiled)."""

import sys

import jax
import jax.numpy as jnp
import pytest

from asteroid_gnc.compiled import mapped_regions, region_cap, release_if_crowded


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc is Linux's")
def test_compiled_programs_hold_regions_until_the_caches_are_released():
    assert region_cap() >= 1000
    held = []
    before = mapped_regions()
    for i in range(150):  # distinct programs, kept alive: their code stays mapped
        f = jax.jit(lambda x, i=i: jnp.sin(x) * i + jnp.cos(x * (i + 1)))
        f(jnp.ones(7)).block_until_ready()
        held.append(f)
    grown = mapped_regions()
    assert grown - before >= 150  # at least one region per compiled program
    assert release_if_crowded(fraction=1.0) is False  # far below the cap: nothing is cleared
    assert mapped_regions() >= grown - 10
    assert release_if_crowded(fraction=0.0) is True
    assert mapped_regions() <= before + 0.2 * (grown - before)  # the programs were unmapped
    assert float(held[3](jnp.ones(7))[0]) == pytest.approx(float(jnp.sin(1.0) * 3 + jnp.cos(4.0)), rel=1e-6)
