"""Model quality: every link's mesh lies within 6 cm of that link's collision primitives."""

import numpy as np

import uaibot_davinci as ud
from uaibot_davinci.robots.coverage import link_coverage, load_obj_vertices


def test_no_vertex_more_than_6cm_outside_its_link_primitives(mesh_dir):
    davinci = ud.create_davinci()
    worst = []
    for arm in davinci.arms:
        cov = link_coverage(arm, mesh_dir)
        assert [c.link for c in cov] == list(range(arm.n))      # every link measured
        for c in cov:
            assert c.n_vertices > 100
            assert c.max_protrusion <= 0.06, (arm.name, c.link, c.max_protrusion)
            worst.append(c.max_protrusion)
    # the primitives are not oversized to pass: the worst links do protrude by centimetres
    assert 0.03 < max(worst) <= 0.06


def test_coverage_does_not_depend_on_configuration(mesh_dir, rng):
    arm = ud.create_davinci().arms[1]
    q = rng.uniform(arm.joint_limits[:, 0], arm.joint_limits[:, 1])
    a, b = link_coverage(arm, mesh_dir), link_coverage(arm, mesh_dir, q)
    np.testing.assert_allclose([c.max_protrusion for c in a], [c.max_protrusion for c in b], atol=1e-9)


def test_protrusion_of_a_vertex_is_its_distance_to_the_union(mesh_dir, tmp_path):
    """A hand-made OBJ: one vertex inside the box, one 5 cm beyond a face."""
    arm = ud.robots.Manipulator([0.0], [0.0], [0.0], [0.0], "R",
                                links=[ud.LinkGeometry([ud.Box(width=0.2, depth=0.2, height=0.2)],
                                                       [ud.MeshRef("https://x/m.obj", np.eye(4))])])
    (tmp_path / "m.obj").write_text("v 0 0 0\nv 0.15 0 0\nf 1 2 1\n")
    np.testing.assert_allclose(load_obj_vertices(tmp_path / "m.obj"), [[0, 0, 0], [0.15, 0, 0]])
    (c,) = link_coverage(arm, tmp_path)
    assert c.inside == 0.5 and abs(c.max_protrusion - 0.05) < 1e-12
