"""Running observation statistics (parallel Welford / Chan et al. update), saved with a policy.

normalize(o) = clip((o - mean) / sqrt(var + eps), -clip, clip).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import jax.numpy as jnp

if TYPE_CHECKING:
    import jax


class RunningStats(NamedTuple):
    count: jnp.ndarray  # () number of samples seen
    mean: jnp.ndarray  # (d,)
    m2: jnp.ndarray  # (d,) sum of squared deviations


def init(dim: int, dtype: jax.typing.DTypeLike = jnp.float32) -> RunningStats:
    return RunningStats(jnp.zeros((), dtype), jnp.zeros((dim,), dtype), jnp.zeros((dim,), dtype))


def update(stats: RunningStats, batch: jax.Array) -> RunningStats:
    """Merge a batch (..., d) into the statistics (Chan, Golub & LeVeque's pairwise formula)."""
    x = batch.reshape(-1, batch.shape[-1]).astype(stats.mean.dtype)
    n_b = jnp.asarray(x.shape[0], stats.count.dtype)
    mean_b = jnp.mean(x, axis=0)
    return merge(stats, n_b, mean_b, jnp.sum((x - mean_b) ** 2, axis=0))


def merge(stats: RunningStats, n_b: jax.Array, mean_b: jax.Array, m2_b: jax.Array) -> RunningStats:
    """Merge the statistics (count n_b, mean mean_b, summed squared deviations m2_b) of a batch:
    mean = mean_a + delta n_b / n, M2 = M2_a + M2_b + delta^2 n_a n_b / n (Chan et al. 1979)."""
    n_b = jnp.asarray(n_b, stats.count.dtype)
    n = stats.count + n_b
    delta = mean_b - stats.mean
    mean = stats.mean + delta * (n_b / jnp.maximum(n, 1.0))
    m2 = stats.m2 + m2_b + delta**2 * (stats.count * n_b / jnp.maximum(n, 1.0))
    return RunningStats(n, mean, m2)


def variance(stats: RunningStats) -> jax.Array:
    """Population variance (ones before any sample, so normalisation is the identity)."""
    return jnp.where(stats.count > 0, stats.m2 / jnp.maximum(stats.count, 1.0), 1.0)


def normalize(stats: RunningStats, obs: jax.Array, eps: float = 1e-8, clip: float = 10.0) -> jax.Array:
    return jnp.clip((obs - stats.mean) / jnp.sqrt(variance(stats) + eps), -clip, clip)
