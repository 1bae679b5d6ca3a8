"""OctoMap-style point insertion: the kernel path equals the plain-torch reference."""

from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import vpp.sensor.depth_camera as depth_camera
from vpp.sensor import DepthCamera, PinholeCamera, integrate_points, integrate_points_reference, world_rays
from vpp.sensor.camera import rotation_from_ypr
from vpp.world import BeliefMap, GridGeometry, Label
from vpp.world.belief import SCAN_FLAG

GEO = GridGeometry((0.0, 0.0, 0.0), 0.05, (24, 20, 12))


def random_scene(gen: torch.Generator, batch: int):
    origins = torch.rand(batch, 3, generator=gen, dtype=torch.float64) * torch.tensor(GEO.size, dtype=torch.float64)
    ypr = (torch.rand(batch, 3, generator=gen, dtype=torch.float64) - 0.5) * torch.tensor([6.3, 1.5, 0.4])
    dirs = world_rays(PinholeCamera(width=12, height=9), rotation_from_ypr(ypr))
    distance = torch.rand(dirs.shape[:2], generator=gen, dtype=torch.float64) * 1.6
    distance[torch.rand(distance.shape, generator=gen) < 0.2] = float("inf")  # no return
    is_roi = torch.rand(distance.shape, generator=gen) < 0.3
    return origins, dirs, distance, is_roi


# ``atomic``: None passes the device's own way (plain stores on the CPU, a compare-and-swap
# on CUDA); True forces the compare-and-swap, which on the CPU tests the CUDA logic.
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), scans=st.integers(1, 4), atomic=st.sampled_from([None, True]))
def test_kernel_insertion_equals_reference(seed, scans, atomic, device):
    gen = torch.Generator().manual_seed(seed)
    fast = BeliefMap(GEO, batch_size=2, mode="probabilistic", device=device)
    slow = BeliefMap(GEO, batch_size=2, mode="probabilistic")
    apply = depth_camera.apply_misses
    for _ in range(scans):
        scan = random_scene(gen, 2)
        depth_camera.apply_misses = lambda *a, **k: apply(*a, **k, atomic=atomic)
        try:
            got = integrate_points(fast, *(t.to(device) for t in scan), max_range=1.5)
        finally:
            depth_camera.apply_misses = apply
        expected = integrate_points_reference(slow, *scan, max_range=1.5)
        assert torch.equal(got.cpu(), expected)
        assert torch.equal(fast.occupancy.cpu(), slow.occupancy)
        assert torch.equal(fast.roi.cpu(), slow.roi)
        assert not (fast.occupancy & SCAN_FLAG).any()


def test_camera_scan_uses_the_same_rule_as_the_reference():
    truth = torch.full((1, *GEO.shape), int(Label.FREE), dtype=torch.uint8)
    truth[0, 18:20] = Label.OCCUPIED
    truth[0, 18:20, 8:12, 4:8] = Label.ROI
    cam = DepthCamera(PinholeCamera(width=16, height=12), depth_noise_std=0.02)
    belief = BeliefMap(GEO, batch_size=1, mode="probabilistic")
    pose = (torch.tensor([[0.2, 0.5, 0.3]]), torch.tensor([[0.1, 0.05, 0.0]]))
    for seed in range(3):
        cam.scan(belief, *pose, ground_truth=truth, generator=torch.Generator().manual_seed(seed))
    labels = belief.labels()[0]
    assert (labels[18:20, 8:12, 4:8] == Label.ROI).any()
    assert (labels == Label.FREE).sum() > 1000
    assert not (belief.occupancy & SCAN_FLAG).any()


def test_flags_are_cleared_even_when_the_pass_fails(monkeypatch):
    belief = BeliefMap(GEO, batch_size=1, mode="probabilistic")
    scan = random_scene(torch.Generator().manual_seed(0), 1)

    def broken(*args, **kwargs):
        raise RuntimeError("kernel failed")

    monkeypatch.setattr(depth_camera, "apply_misses", broken)
    with pytest.raises(RuntimeError, match="kernel failed"):
        integrate_points(belief, *scan, max_range=1.5)
    assert not (belief.occupancy & SCAN_FLAG).any()
