"""Physics tests run in float64."""

import asteroid_gnc

asteroid_gnc.enable_x64()
