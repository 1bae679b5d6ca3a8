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


# -- the reference's reach: rays ending on the plane of the corner rays -------------------

#: The reference's camera (conf/sensor/paper_task.yaml): its corner rays span 80 x 74 deg.
REFERENCE_CAMERA = PinholeCamera(v_fov_deg=74.0, range_mode="plane")


def _frame_volume(cam: PinholeCamera, sub: int = 8) -> float:
    """The volume a frame's rays sweep, m^3: sum of r^3 / 3 d(solid angle) over the image plane."""
    ty, tz = math.tan(math.radians(cam.h_fov_deg) / 2), math.tan(math.radians(cam.v_fov_deg) / 2)
    ny, nz = cam.width * sub, cam.height * sub
    y = (torch.arange(ny, dtype=torch.float64) + 0.5) / ny * 2 * ty - ty
    z = (torch.arange(nz, dtype=torch.float64) + 0.5) / nz * 2 * tz - tz
    zz, yy = torch.meshgrid(z, y, indexing="ij")
    plane = torch.stack((torch.ones_like(yy), yy, zz), dim=-1)
    norm = plane.norm(dim=-1)
    solid_angle = (2 * ty / ny) * (2 * tz / nz) / norm**3
    return float((cam.reach(plane / norm.unsqueeze(-1)) ** 3 / 3 * solid_angle).sum())


def test_plane_reach_of_the_reference_camera():
    cam = REFERENCE_CAMERA
    # The reference's corner rays: the axis turned 40 deg about up, then 30 deg about the side.
    c40, s40, c30, s30 = (f(math.radians(a)) for a in (40, 30) for f in (math.cos, math.sin))
    reference_corner = torch.tensor([c40 * c30, s40 * c30, s30], dtype=torch.float64)
    torch.testing.assert_close(cam.corner_directions()[0], reference_corner, atol=2e-4, rtol=0)
    # 1.99 m straight ahead, 3.0 m along the corner rays.
    assert cam.plane_distance == pytest.approx(3.0 * c40 * c30, abs=1e-3) and round(cam.plane_distance, 2) == 1.99
    torch.testing.assert_close(cam.reach(cam.corner_directions()), torch.full((4,), 3.0, dtype=torch.float64))
    ranges = cam.ray_ranges()
    assert ranges.shape == (60, 80)
    # Pixel centres: the four around the axis reach 1.99 m, the corner pixels nearly 3 m.
    assert ranges[29:31, 39:41].flatten().tolist() == pytest.approx([1.99] * 4, abs=2e-3)
    assert ranges[[0, 0, -1, -1], [0, -1, 0, -1]].tolist() == pytest.approx([2.98] * 4, abs=1e-2)
    assert float(ranges.min()) >= cam.plane_distance and float(ranges.max()) < 3.0


def test_plane_reach_of_the_paper_camera_and_the_default():
    # 80 x 60 deg: the corners are 45.5 deg off the axis, the plane 2.10 m ahead.
    assert PinholeCamera(range_mode="plane").plane_distance == pytest.approx(
        3.0 / math.sqrt(1 + math.tan(math.radians(40)) ** 2 + math.tan(math.radians(30)) ** 2)
    )
    assert PinholeCamera().range_mode == "sphere"
    assert torch.equal(PinholeCamera().ray_ranges(), torch.full((60, 80), 3.0, dtype=torch.float64))
    with pytest.raises(ValueError, match="range_mode"):
        PinholeCamera(range_mode="cube")


def test_a_default_frame_sweeps_1_8_times_the_references_volume():
    default = _frame_volume(PinholeCamera())
    # A 3 m sphere over the 80 x 60 deg frustum: 9 x its solid angle, 4 asin(sin 40 sin 30).
    solid_angle = 4 * math.asin(math.sin(math.radians(40)) * math.sin(math.radians(30)))
    assert default == pytest.approx(9 * solid_angle, rel=1e-3)
    # The reference's: a pyramid to the plane 1.99 m ahead over its 80 x 74 deg rectangle.
    reference = _frame_volume(REFERENCE_CAMERA)
    d = REFERENCE_CAMERA.plane_distance
    pyramid = d**3 / 3 * 2 * math.tan(math.radians(40)) * 2 * math.tan(math.radians(37))
    assert reference == pytest.approx(pyramid, rel=1e-3)
    assert default / reference == pytest.approx(1.77, abs=0.01)


#: A world long enough for the 3 m range: 4 x 4 x 3 m at 5 cm.
FAR = GridGeometry((0.0, 0.0, 0.0), 0.05, (80, 80, 60))
FAR_POSE = (torch.tensor([[0.2, 2.0, 1.5]]), torch.zeros(1, 3))  # looking along +x


def _wall_ahead(distance: float) -> torch.Tensor:
    """A wall 2 cells thick whose near face lies ``distance`` metres ahead of ``FAR_POSE``."""
    labels = torch.full((1, *FAR.shape), int(Label.FREE), dtype=torch.uint8)
    i = round((0.2 + distance) / FAR.resolution)
    labels[0, i : i + 2] = Label.OCCUPIED
    return labels


@pytest.mark.parametrize("mode", ["ideal", "probabilistic"])
def test_a_wall_is_seen_only_within_the_plane(mode):
    def scan(cam: PinholeCamera, distance: float):
        truth = _wall_ahead(distance)
        belief = BeliefMap(FAR, batch_size=1, mode=mode)
        if mode == "ideal":
            belief.reset(truth)
        out = DepthCamera(cam).scan(belief, *FAR_POSE, ground_truth=None if mode == "ideal" else truth)
        return out, belief

    sphere = PinholeCamera(v_fov_deg=74.0)
    # 1.90 m ahead, inside the plane: both reaches see the whole wall, the same way.
    near_plane, _ = scan(REFERENCE_CAMERA, 1.90)
    near_sphere, _ = scan(sphere, 1.90)
    assert (near_plane.label == Label.OCCUPIED).all()
    assert torch.equal(near_plane.depth, near_sphere.depth) and torch.equal(near_plane.label, near_sphere.label)
    # 2.10 m ahead, beyond the plane: the 3 m sphere sees its middle, the plane reach none of it.
    far_sphere, _ = scan(sphere, 2.10)
    far_plane, belief = scan(REFERENCE_CAMERA, 2.10)
    assert (far_sphere.label[0, 25:35, 35:45] == Label.OCCUPIED).all()
    assert (far_plane.label == 0).all() and (far_plane.depth == 0).all()
    # Nothing beyond the plane became known (free cells stop at the plane, within one cell).
    known = torch.nonzero(belief.labels().reshape(FAR.shape) != Label.UNKNOWN)
    assert float(FAR.cell_to_world(known)[:, 0].max()) - 0.2 <= REFERENCE_CAMERA.plane_distance + FAR.resolution


def test_plane_scan_matches_cpu(device):
    """Per-ray ranges on ``device`` give the CPU's scan (on the CPU: the same run twice)."""
    truth = _wall_ahead(1.95)  # between the plane (1.99 m ahead) and the wall: some rays end short of it
    truth[0, :, :, :10] = Label.ROI  # and a floor of fruit
    scans = []
    for on in ("cpu", device):
        belief = BeliefMap(FAR, batch_size=1, device=on)
        belief.reset(truth)
        scan = DepthCamera(REFERENCE_CAMERA).scan(belief, FAR_POSE[0].to(on), FAR_POSE[1].to(on))
        scans.append((scan.depth.cpu(), scan.new_counts.cpu(), belief.labels().cpu()))
    for x, y in zip(*scans, strict=True):
        torch.testing.assert_close(x, y)
