"""One generator module per species; each exposes `build(rng, test_model) -> MeshBuilder`."""
