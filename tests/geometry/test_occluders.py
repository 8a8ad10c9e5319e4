"""Ray-castable occluders (geometry/occluders.py): the surfels against an independent intersection test."""

import numpy as np

from sempnbv_cli.geometry.occluders import SurfelMap


def test_a_surfel_hides_exactly_the_rays_that_cross_its_square():
    """SurfelMap against an independent segment-square intersection: random rays from eyes above and below one
    tilted square, ending short of their targets by the tolerance."""
    rng = np.random.default_rng(5)
    centre, normal = np.array([0.1, -0.2, 0.3]), np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0])
    half = 0.002
    surfel = SurfelMap(centre[None], normal[None], np.array([half]))
    eyes = centre + rng.normal(0.0, 0.01, (10000, 3))
    targets = centre + rng.normal(0.0, 0.004, (10000, 3))
    tol = rng.uniform(0.0, 0.003, 10000)
    reached = surfel.reaches_pairs(eyes, targets, tol)
    # where the segment eye → (target − tol along the ray) crosses the square's plane, and whether inside it
    d = targets - eyes
    dist = np.linalg.norm(d, axis=1)
    end = eyes + d * (np.maximum(dist - tol, 0.0) / dist)[:, None]
    se, sn = (eyes - centre) @ normal, (end - centre) @ normal
    crosses = se * sn < 0
    t = se / np.where(crosses, se - sn, 1.0)
    hit = eyes + (end - eyes) * t[:, None] - centre
    # the square's in-plane axes: any orthonormal pair, so test with the largest in-plane coordinate over
    # the square's own axes, recovered from SurfelMap's construction rule
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(normal, helper)
    u /= np.linalg.norm(u)
    w = np.cross(normal, u)
    inside = (np.abs(hit @ u) < half) & (np.abs(hit @ w) < half)
    blocked = crosses & inside
    # rays that pass within float32 precision of the square's edges may go either way
    edge = crosses & (np.abs(np.maximum(np.abs(hit @ u), np.abs(hit @ w)) - half) < 1e-6)
    assert blocked.sum() > 300 and (~blocked).sum() > 300
    np.testing.assert_array_equal(reached[~edge], ~blocked[~edge])
