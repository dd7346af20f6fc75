"""asteroid_gnc: seeker-based adaptive guidance for asteroid close-proximity operations.

Reproduces and extends Gaudet, Linares & Furfaro, "Seeker based Adaptive Guidance via
Reinforcement Meta-Learning Applied to Asteroid Close Proximity Operations" (AAS 19-628).

Layers (imports go one way): ``config`` -> ``physics`` -> ``scenario`` -> ``sensors`` -> ``env`` ->
``learning`` -> ``policies`` -> ``evaluation`` -> ``recipe``/``reports`` -> ``cli``; the file format
(``learning.checkpoint``) and ``runtime`` are NumPy only.
"""

__version__ = "0.1.0"


def enable_x64() -> None:
    """Enable float64 in JAX (needed for ``dtype="float64"`` configs and physics tests)."""
    import jax

    jax.config.update("jax_enable_x64", True)


ENV_ID = "asteroid_gnc/AsteroidLanding-v0"


def register_gymnasium() -> None:
    """Register ``ENV_ID`` with Gymnasium if it is installed (idempotent; done on import)."""
    # by entry-point strings, so importing the package (e.g. asteroid_gnc.runtime) does not import JAX
    try:
        import gymnasium
    except ImportError:  # gymnasium missing: the functional core still works
        return
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID,
            entry_point="asteroid_gnc.gym:AsteroidLandingEnv",
            vector_entry_point="asteroid_gnc.gym:AsteroidLandingVectorEnv",
            disable_env_checker=False,
        )


register_gymnasium()
