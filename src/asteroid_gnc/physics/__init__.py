"""Physics core: pure, jittable JAX functions over raw arrays (single episode; vmap for batches).

Frames: ``N`` inertial (asteroid-centred, non-rotating), ``A`` asteroid body (rotating with the
asteroid), ``B`` spacecraft body, ``S`` stabilized seeker platform (fixed in ``N``).
"""
