"""The da Vinci Si model against the upstream uaibot 1.2.7 numbers (shared/reference)."""

import numpy as np
import pytest

import uaibot_davinci as ud
from test_chain import fd_jacobian


@pytest.fixture(scope="module")
def davinci():
    return ud.create_davinci()


def test_structure(davinci, ref):
    assert [a.n for a in davinci.arms] == [10, 9, 9, 9]
    for arm, r in zip(davinci.arms, ref["arms"]):
        assert arm.n_primitives == r["n_collision_primitives"]
        np.testing.assert_array_equal(arm.joint_limits, r["joint_limits"])
        np.testing.assert_array_equal(arm.q0, r["q0"])
        types = "".join("R" if t == 0 else "P" for t in arm.joint_types)
        assert types == r["joint_types"]
    assert len(davinci.chest.local_primitives) == 5
    assert len(davinci.chest.meshes) == len(ref["chest"]["meshes"])


def test_joint_roles_match_upstream_passive_joints(davinci, ref):
    info = ref["arms_passive_joints_from_code_comments"]
    for arm in davinci.arms:
        key = "arm1 (index 0, 10 joints)" if arm.n == 10 else "arm2/arm3/arm4 (index 1..3, 9 joints)"
        passive = sorted(np.concatenate([arm.setup_joints, arm.coupled_joints]).tolist())
        assert passive == info[key]["passive_0based"]
        assert arm.active_joints.tolist() == info[key]["active_0based"]
        # the parallelogram's joints copy the second active joint
        assert {c.leader for c in arm.couplings} == {int(arm.active_joints[1])}
        assert sorted(c.follower for c in arm.couplings) == arm.coupled_joints.tolist()
    # thesis rows for the 9-joint arm: q[6]-q[5] and q[7]-q[5] constant
    arm1 = davinci.arms[1]
    assert {(c.follower, c.leader, c.ratio) for c in arm1.couplings} == {(6, 5, 1.0), (7, 5, 1.0)}


def test_fk_equals_reference_vectors(davinci, ref):
    count = 0
    for arm, r in zip(davinci.arms, ref["arms"]):
        cases = [{"q": r["q0"], **r["fk_at_q0"]}] + r["fk_test_vectors"]
        for case in cases:
            q = np.array(case["q"])
            np.testing.assert_allclose(arm.fkm(q), case["htm_eef"], rtol=0, atol=1e-9)
            np.testing.assert_allclose(arm.fkm(q, axis="dh"), case["htm_dh"], rtol=0, atol=1e-9)
            count += 1
        # batched path agrees with the reference too
        Q = np.array([c["q"] for c in r["fk_test_vectors"]])
        np.testing.assert_allclose(arm.fkm(Q), [c["htm_eef"] for c in r["fk_test_vectors"]], atol=1e-9)
    assert count == sum(1 + len(r["fk_test_vectors"]) for r in ref["arms"])


def test_jacobian_equals_reference_vectors(davinci, ref):
    for arm, r in zip(davinci.arms, ref["arms"]):
        for case in r["fk_test_vectors"]:
            np.testing.assert_allclose(arm.jac_geo(np.array(case["q"])), case["jac_geo_eef"], atol=1e-9)


def test_jacobian_equals_finite_difference(davinci, rng):
    for arm in davinci.arms:
        for _ in range(4):
            q = rng.uniform(arm.joint_limits[:, 0], arm.joint_limits[:, 1])
            np.testing.assert_allclose(arm.jac_geo(q), fd_jacobian(arm, q), atol=1e-6)


def test_point_jacobian_of_primitive_centres_equals_finite_difference(davinci, rng):
    h = 1e-6
    for arm in davinci.arms:
        q = rng.uniform(arm.joint_limits[:, 0], arm.joint_limits[:, 1])
        centres = lambda qq: arm.primitive_arrays(qq).pos
        fd = np.stack([(centres(q + h * e) - centres(q - h * e)) / (2 * h) for e in np.eye(arm.n)], -1)
        J = arm.jac_points(q, arm.primitive_link, centres(q))
        assert J.shape == (arm.n_primitives, 3, arm.n)
        np.testing.assert_allclose(J, fd, atol=1e-6)


def test_primitive_world_poses_equal_reference(davinci, ref):
    """World pose = reference world_T_dh[link] @ reference htm_link, for q0 and every test q."""
    for arm, r in zip(davinci.arms, ref["arms"]):
        cases = [{"q": r["q0"], **r["fk_at_q0"]}] + r["fk_test_vectors"]
        for case in cases:
            q = np.array(case["q"])
            packed = arm.primitive_arrays(q)
            objects = arm.primitives(q)
            row = 0
            for link, prims in enumerate(r["collision_primitives"]):
                for j, p in enumerate(prims):
                    want = np.array(case["htm_dh"][link]) @ np.array(p["htm_link"])
                    np.testing.assert_allclose(packed.htm[row], want, atol=1e-9)
                    np.testing.assert_allclose(objects[link][j].htm, want, atol=1e-9)
                    assert type(objects[link][j]).__name__ == p["type"]
                    if p["type"] == "Box":
                        dims = [objects[link][j].width, objects[link][j].depth, objects[link][j].height]
                        assert dims == [p["width"], p["depth"], p["height"]]
                    else:
                        assert [objects[link][j].radius, objects[link][j].height] == [p["radius"], p["height"]]
                    assert packed.kind[row] == objects[link][j].kind
                    row += 1
            assert row == arm.n_primitives


def test_meshes_assemble_the_cad_model(davinci, ref):
    """At the CAD pose every link mesh lands on the common CAD frame (upstream's reconstruction)."""
    for arm, r in zip(davinci.arms, ref["arms"]):
        q = np.array(r["cad_pose_q"])
        for link_poses in arm.mesh_poses(q):
            for pose in link_poses:
                np.testing.assert_allclose(pose, r["world_T_cad_frame"], atol=1e-9)
        urls = [[m.url for m in geo.meshes] for geo in arm.links]
        assert urls == r["mesh_urls"]
    for pose, m in zip(davinci.chest.mesh_poses(), ref["chest"]["meshes"]):
        np.testing.assert_allclose(pose, m["htm"], atol=1e-12)


def test_chest_boxes_are_the_thesis_parts(davinci, ref):
    for box, part in zip(davinci.chest.primitives, ref["thesis_scene"]["stat_parts"]):
        np.testing.assert_allclose(box.htm, part["htm"], atol=1e-12)
        assert [box.width, box.depth, box.height] == [part["width"], part["depth"], part["height"]]


def test_htm_places_the_whole_cart(rng):
    cart = ud.trn([0.4, -1.2, 0.05]) @ ud.rotz(0.7) @ ud.rotx(0.05)
    moved, home = ud.create_davinci(htm=cart), ud.create_davinci()
    for a_m, a_h in zip(moved.arms, home.arms):
        q = rng.uniform(a_h.joint_limits[:, 0], a_h.joint_limits[:, 1])
        np.testing.assert_allclose(a_m.fkm(q), cart @ a_h.fkm(q), atol=1e-12)
        np.testing.assert_allclose(a_m.primitive_arrays(q).htm, cart @ a_h.primitive_arrays(q).htm, atol=1e-12)
        for pm, ph in zip(sum(a_m.mesh_poses(q), []), sum(a_h.mesh_poses(q), [])):
            np.testing.assert_allclose(pm, cart @ ph, atol=1e-12)
        # the Jacobian is the home one seen in the moved frame
        J_m, J_h = a_m.jac_geo(q), a_h.jac_geo(q)
        R = cart[:3, :3]
        np.testing.assert_allclose(J_m[:3], R @ J_h[:3], atol=1e-12)
        np.testing.assert_allclose(J_m[3:], R @ J_h[3:], atol=1e-12)
    for bm, bh in zip(moved.chest.primitives, home.chest.primitives):
        np.testing.assert_allclose(bm.htm, cart @ bh.htm, atol=1e-12)
    for pm, ph in zip(moved.chest.mesh_poses(), home.chest.mesh_poses()):
        np.testing.assert_allclose(pm, cart @ ph, atol=1e-12)


def test_bad_input_is_named(davinci):
    arm = davinci.arms[1]
    with pytest.raises(ValueError, match=r"q must have shape \(9,\)"):
        arm.fkm(np.zeros(10))
    with pytest.raises(ValueError, match="finite"):
        arm.fkm(np.full(9, np.nan))
    with pytest.raises(ValueError, match="arm index"):
        davinci.arms[4]
    with pytest.raises(ValueError, match="arm index"):
        davinci.arms["1"]
    with pytest.raises(ValueError, match="htm"):
        ud.create_davinci(htm=np.ones((4, 4)))
    with pytest.raises(ValueError, match=r"htm must be a \(4, 4\)"):
        ud.create_davinci(htm=np.eye(3))


def test_limits_check_on_the_arm(davinci):
    arm = davinci.arms[1]
    q = arm.q0.copy()
    assert arm.within_limits(q)
    q[0] = arm.joint_limits[0, 1] + 0.1
    assert not arm.within_limits(q)
    assert arm.limit_violation(q)[0] == pytest.approx(0.1)
    arm.fkm(q)  # kinematics still answers


def test_model_data_is_in_the_package():
    data = ud.load_model_data()
    assert len(data["arms"]) == 4 and "provenance" in data
