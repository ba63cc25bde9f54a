"""The compiled engine: right-hand side, integrators, batching. Internal; the public entry
points are :func:`encircle.simulate` and :func:`encircle.simulate_many`."""
