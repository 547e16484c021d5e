"""pybullet-backed simulated robot world for TLI: table, scale, arm, camera, scenario objects."""
