"""Pinhole model, pose convention and the depth camera in both belief modes."""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from vpp.sensor import DepthCamera, PinholeCamera, pack_labels, rotation_from_ypr
from vpp.world import BeliefMap, CoverageTargets, GridGeometry, Label


@settings(max_examples=30, deadline=None)
@given(
    hfov=st.floats(20, 150),
    vfov=st.floats(20, 150),
    width=st.integers(1, 64),
    height=st.integers(1, 48),
)
def test_rays_reproject_to_their_pixel_centres(hfov, vfov, width, height):
    cam = PinholeCamera(h_fov_deg=hfov, v_fov_deg=vfov, width=width, height=height)
    dirs = cam.ray_directions(dtype=torch.float64)
    fx, fy = cam.focal_lengths
    torch.testing.assert_close(dirs.norm(dim=-1), torch.ones(height, width, dtype=torch.float64))
    # Project back through the pinhole: u = W/2 - fx * y / x, v = H/2 - fy * z / x.
    u = width / 2 - fx * dirs[..., 1] / dirs[..., 0]
    v = height / 2 - fy * dirs[..., 2] / dirs[..., 0]
    expected_u = torch.arange(width, dtype=torch.float64) + 0.5
    expected_v = torch.arange(height, dtype=torch.float64) + 0.5
    torch.testing.assert_close(u, expected_u.expand(height, width))
    torch.testing.assert_close(v, expected_v.unsqueeze(1).expand(height, width))


def test_field_of_view_edges_match_the_angles():
    cam = PinholeCamera()  # 80 x 60 degrees
    dirs = cam.ray_directions(dtype=torch.float64)
    fx, fy = cam.focal_lengths
    # The image plane edge (pixel boundary, not centre) is at the half field of view.
    assert math.degrees(math.atan((cam.width / 2) / fx)) == pytest.approx(40.0)
    assert math.degrees(math.atan((cam.height / 2) / fy)) == pytest.approx(30.0)
    # Top-left ray points left (+y) and up (+z); the angles stay inside the FOV.
    top_left = dirs[0, 0]
    assert top_left[1] > 0 and top_left[2] > 0
    assert math.degrees(math.atan2(float(top_left[1]), float(top_left[0]))) < 40.0
    # Unlike a flat rectangle of targets, the vertical angle of a corner ray is within 30 deg
    # of the optical axis in the vertical plane of its column.
    assert math.degrees(math.atan2(float(top_left[2]), float(top_left[0]))) < 30.0


def test_rotation_convention():
    fwd = lambda ypr: rotation_from_ypr(torch.tensor(ypr, dtype=torch.float64))[:, 0]  # noqa: E731
    torch.testing.assert_close(fwd([0.0, 0.0, 0.0]), torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64))
    torch.testing.assert_close(fwd([math.pi / 2, 0, 0]), torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64))
    # Positive pitch looks down.
    torch.testing.assert_close(fwd([0, math.pi / 2, 0]), torch.tensor([0.0, 0.0, -1.0], dtype=torch.float64))
    R = rotation_from_ypr(torch.randn(5, 3, dtype=torch.float64))
    torch.testing.assert_close(R @ R.transpose(-1, -2), torch.eye(3, dtype=torch.float64).expand(5, 3, 3))
    torch.testing.assert_close(torch.linalg.det(R), torch.ones(5, dtype=torch.float64))


def test_bad_intrinsics_raise():
    with pytest.raises(ValueError, match="h_fov_deg"):
        PinholeCamera(h_fov_deg=180)
    with pytest.raises(ValueError, match="width"):
        PinholeCamera(width=0)
    with pytest.raises(ValueError, match="max_range"):
        PinholeCamera(max_range=-1.0)


GEO = GridGeometry((0.0, 0.0, 0.0), 0.05, (40, 40, 20))


def wall_world(label: Label = Label.OCCUPIED) -> torch.Tensor:
    labels = torch.full((1, *GEO.shape), int(Label.FREE), dtype=torch.uint8)
    labels[0, 30:32, :, :] = label  # a wall filling the plane x = 1.5 .. 1.6 m
    return labels


def test_depth_of_a_wall_is_planar_depth():
    belief = BeliefMap(GEO, batch_size=1)
    belief.reset(wall_world())
    cam = DepthCamera(PinholeCamera(width=16, height=12, h_fov_deg=60, v_fov_deg=45))
    scan = cam.scan(belief, torch.tensor([[1.0, 1.0, 0.5]]), torch.zeros(1, 3))
    # Every pixel sees the wall 0.5 m ahead along the optical axis.
    torch.testing.assert_close(scan.depth, torch.full((1, 12, 16), 0.5))
    assert (scan.label == Label.OCCUPIED).all()
    # The counted new cells are exactly the cells the belief now knows.
    known = belief.known_counts()
    assert scan.new_counts[0, 0] == 0
    assert torch.equal(scan.new_counts[:, 1:], known[:, 1:])


def test_depth_is_zero_without_return_and_camera_looks_where_posed():
    belief = BeliefMap(GEO, batch_size=2)
    belief.reset(wall_world(Label.ROI))
    cam = DepthCamera(PinholeCamera(width=8, height=6, max_range=1.0))
    ypr = torch.tensor([[0.0, 0.0, 0.0], [math.pi, 0.0, 0.0]])  # towards the wall, away from it
    scan = cam.scan(belief, torch.tensor([[1.0, 1.0, 0.5], [1.0, 1.0, 0.5]]), ypr)
    assert (scan.depth[0] > 0).all() and (scan.depth[1] == 0).all()
    assert scan.new_counts[0, Label.ROI] > 0 and scan.new_counts[1, Label.ROI] == 0


def test_depth_noise_has_the_configured_spread():
    belief = BeliefMap(GEO, batch_size=1)
    belief.reset(wall_world())
    cam = DepthCamera(PinholeCamera(width=80, height=60, h_fov_deg=30, v_fov_deg=20), depth_noise_std=0.01)
    gen = torch.Generator().manual_seed(0)
    scan = cam.scan(belief, torch.tensor([[1.0, 1.0, 0.5]]), torch.zeros(1, 3), generator=gen)
    clean = DepthCamera(cam.camera).scan(belief, torch.tensor([[1.0, 1.0, 0.5]]), torch.zeros(1, 3))
    err = scan.depth - clean.depth
    assert abs(float(err.mean())) < 0.001
    assert float(err.std()) == pytest.approx(0.01, rel=0.1)


def test_probabilistic_camera_marks_fruit_cells_roi_after_repeated_scans():
    truth = wall_world(Label.ROI)
    belief = BeliefMap(GEO, batch_size=1, mode="probabilistic")
    cam = DepthCamera(PinholeCamera(width=16, height=12))
    pose = (torch.tensor([[1.0, 1.0, 0.5]]), torch.zeros(1, 3))
    first = cam.scan(belief, *pose, ground_truth=truth)
    labels = belief.labels().reshape(-1)
    hit_cells = torch.nonzero(labels == Label.ROI).squeeze(-1)
    assert hit_cells.numel() > 0 and first.new_counts[0, Label.ROI] == hit_cells.numel()
    assert (truth.reshape(-1)[hit_cells] == Label.ROI).all()  # only true fruit cells
    assert first.new_counts[0, Label.FREE] == int((labels == Label.FREE).sum())
    second = cam.scan(belief, *pose, ground_truth=truth)
    assert second.new_counts.sum() == 0  # same scan again: log-odds grow, labels stay


def test_ideal_and_probabilistic_agree_on_a_noise_free_first_scan():
    truth = torch.full((1, *GEO.shape), int(Label.FREE), dtype=torch.uint8)
    gen = torch.Generator().manual_seed(3)
    solid = torch.rand(GEO.shape, generator=gen) < 0.01
    truth[0][solid] = Label.OCCUPIED
    truth[0][solid & (torch.rand(GEO.shape, generator=gen) < 0.3)] = Label.ROI
    ideal = BeliefMap(GEO, batch_size=1)
    ideal.reset(truth)
    prob = BeliefMap(GEO, batch_size=1, mode="probabilistic")
    cam = DepthCamera(PinholeCamera(width=24, height=18))
    pose = (torch.tensor([[0.3, 1.0, 0.5]]), torch.tensor([[0.2, 0.1, 0.0]]))
    a = cam.scan(ideal, *pose)
    b = cam.scan(prob, *pose, ground_truth=truth)
    assert torch.equal(a.depth, b.depth)
    assert torch.equal(ideal.labels(), prob.labels())
    assert torch.equal(a.new_counts, b.new_counts)
    cov = ideal.coverage(CoverageTargets.from_ground_truth(truth))
    assert 0 < float(cov.occupied[0]) < 1


def test_probabilistic_environments_pick_their_ground_truth():
    truths = torch.cat([wall_world(Label.ROI), wall_world(Label.OCCUPIED)])
    cam = DepthCamera(PinholeCamera(width=8, height=6))
    pose = (torch.tensor([[1.0, 1.0, 0.5]] * 3), torch.zeros(3, 3))
    belief = BeliefMap(GEO, batch_size=3, mode="probabilistic")
    scan = cam.scan(belief, *pose, ground_truth=pack_labels(truths), world_index=torch.tensor([1, 0, 1]))
    assert scan.label[:, 3, 4].tolist() == [Label.OCCUPIED, Label.ROI, Label.OCCUPIED]
    assert scan.new_counts[:, Label.ROI].tolist() == [0, int(scan.new_counts[1, Label.ROI]), 0]
    assert scan.new_counts[1, Label.ROI] > 0


def test_scan_argument_errors():
    cam = DepthCamera(PinholeCamera(width=4, height=3))
    ideal = BeliefMap(GEO, batch_size=1)
    ideal.reset(wall_world())
    with pytest.raises(ValueError, match="already holds"):
        cam.scan(ideal, torch.zeros(1, 3), torch.zeros(1, 3), ground_truth=wall_world())
    with pytest.raises(ValueError, match="needs the ground truth"):
        cam.scan(BeliefMap(GEO, 1, mode="probabilistic"), torch.zeros(1, 3), torch.zeros(1, 3))
    with pytest.raises(ValueError, match="depth_noise_std"):
        DepthCamera(depth_noise_std=-0.1)


def test_scan_matches_cpu(device):
    """A scan on ``device`` gives the CPU's depth, counts and belief (on the CPU: the same run twice)."""
    truth = wall_world(Label.ROI)
    cam = DepthCamera(PinholeCamera(width=16, height=12))
    pose = (torch.tensor([[0.3, 1.0, 0.5]]), torch.tensor([[0.2, 0.1, 0.0]]))
    scans = []
    for on in ("cpu", device):
        belief = BeliefMap(GEO, batch_size=1, device=on)
        belief.reset(truth)
        scan = cam.scan(belief, pose[0].to(on), pose[1].to(on))
        scans.append((scan.depth.cpu(), scan.new_counts.cpu(), belief.labels().cpu()))
    for x, y in zip(*scans, strict=True):
        torch.testing.assert_close(x, y)
