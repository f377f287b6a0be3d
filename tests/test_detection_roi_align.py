"""Rotated ROI align: the fast grid_sample version against the readable loop, hand-computed values, symmetries."""

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib.detection.roi_align import rotated_roi_align, rotated_roi_align_reference
from course_lib.grasp import to_corners


def random_case(seed, batch=2, channels=3, hf=6, wf=7, k=12, stride=8, dtype=torch.float64):
    """Random features and rois: centres from 4 cells off the image to 4 past it, sizes 0 to 4 cells, any angle."""
    g = torch.Generator().manual_seed(seed)
    u = lambda *shape: torch.rand(*shape, generator=g, dtype=dtype)  # noqa: E731
    features = torch.randn(batch, channels, hf, wf, generator=g, dtype=dtype)
    h_img, w_img = hf * stride, wf * stride
    rois = torch.stack([
        torch.randint(0, batch, (k,), generator=g).to(dtype),
        u(k) * (w_img + 8 * stride) - 4 * stride,
        u(k) * (h_img + 8 * stride) - 4 * stride,
        u(k) * 4 * stride,
        u(k) * 4 * stride,
        (u(k) - 0.5) * 4 * math.pi,
    ], dim=1)
    # and rois on the image's edges and corners, one of zero size, one larger than the image
    edges = torch.tensor([[0, 0, 0, 20, 10, 0.3], [1, w_img, h_img, 16, 8, -1.2], [0, w_img, 0, 30, 12, 2.0],
                          [1, 0, h_img / 2, 12, 12, math.pi / 2], [0, w_img / 2, h_img / 2, 0, 0, 0.0],
                          [1, w_img / 2, h_img / 2, 3 * w_img, 2 * h_img, 0.7]], dtype=dtype)
    return features, torch.cat([rois, edges])


@pytest.mark.parametrize("output_size, sampling_ratio", [((3, 4), 2), ((1, 1), 1), ((2, 3), 3)])
def test_fast_equals_reference(output_size, sampling_ratio):
    features, rois = random_case(0)
    fast = rotated_roi_align(features, rois, output_size, 1 / 8, sampling_ratio)
    slow = rotated_roi_align_reference(features, rois, output_size, 1 / 8, sampling_ratio)
    assert fast.shape == (rois.shape[0], 3) + output_size
    assert torch.allclose(fast, slow, atol=1e-12, rtol=0)
    assert fast.abs().sum() > 0


def test_float32_close_to_reference():
    features, rois = random_case(1, dtype=torch.float32)
    fast = rotated_roi_align(features, rois, (3, 3))
    assert fast.dtype == torch.float32
    slow = rotated_roi_align_reference(features, rois, (3, 3))
    assert torch.allclose(fast.double(), slow, atol=1e-5)


def test_gradcheck_wrt_features():
    features, rois = random_case(2, batch=2, channels=2, hf=4, wf=5, k=4)
    features.requires_grad_(True)
    assert torch.autograd.gradcheck(lambda f: rotated_roi_align(f, rois, (2, 2), 1 / 8, 2), (features,))


def test_fast_gradient_equals_reference_gradient():
    """Gradients wrt the features, and wrt the rectangles (x, y, w, h, theta) too."""
    features, rois = random_case(3, k=6)
    upstream = torch.randn(rois.shape[0], 3, 2, 3, generator=torch.Generator().manual_seed(4), dtype=torch.float64)
    grads = []
    for fn in (rotated_roi_align, rotated_roi_align_reference):
        f, r = features.clone().requires_grad_(True), rois.clone().requires_grad_(True)
        (fn(f, r, (2, 3), 1 / 8, 2) * upstream).sum().backward()
        grads.append((f.grad, r.grad))
    (gf_fast, gr_fast), (gf_ref, gr_ref) = grads
    assert gf_fast.abs().sum() > 0
    assert torch.allclose(gf_fast, gf_ref, atol=1e-12)
    assert torch.allclose(gr_fast[:, 1:], gr_ref[:, 1:], atol=1e-9)


def ramp(hf=6, wf=8, dtype=torch.float64):
    """f[row, col] = 10 * row + col, one image, one channel."""
    return (10 * torch.arange(hf, dtype=dtype)[:, None] + torch.arange(wf, dtype=dtype)).expand(1, 1, hf, wf)


@pytest.mark.parametrize("fn", [rotated_roi_align, rotated_roi_align_reference])
def test_theta_zero_on_a_ramp(fn):
    """A 4 x 2 rectangle at (4, 3), stride 1, 2 x 2 bins of 2 x 2 samples.

    Bin centres along the opening (x): 4 - 2 + 1 = 3 and 5; along the jaw (y): 3 - 1 + 0.5 = 2.5 and 3.5.
    Feature coordinates (minus 0.5): x 2.5 and 4.5, y 2 and 3.  The ramp is linear and every sample is
    inside, so each bin is the ramp at its centre: 10 * 2 + 2.5 = 22.5, 24.5; 32.5, 34.5.
    """
    out = fn(ramp(), torch.tensor([[0, 4, 3, 4, 2, 0.0]]), (2, 2), spatial_scale=1, sampling_ratio=2)
    assert torch.allclose(out[0, 0].double(), torch.tensor([[22.5, 24.5], [32.5, 34.5]], dtype=torch.float64))


@pytest.mark.parametrize("fn", [rotated_roi_align, rotated_roi_align_reference])
def test_theta_half_pi_on_a_ramp(fn):
    """theta = pi/2: the opening u = (0, -1) points up the screen, the jaw v = (1, 0) to the right.

    A 4 x 2 rectangle at (4, 3): the columns sit at y = 3 + 1 = 4 and 3 - 1 = 2 (going up), the rows at
    x = 4 - 0.5 = 3.5 and 4.5.  Feature coordinates: y 3.5 and 1.5, x 3 and 4, so
    out = [[10*3.5 + 3, 10*1.5 + 3], [10*3.5 + 4, 10*1.5 + 4]] = [[38, 18], [39, 19]].
    """
    out = fn(ramp(), torch.tensor([[0, 4, 3, 4, 2, math.pi / 2]]), (2, 2), spatial_scale=1, sampling_ratio=2)
    assert torch.allclose(out[0, 0].double(), torch.tensor([[38.0, 18.0], [39.0, 19.0]], dtype=torch.float64))


def test_anchor_centre_lands_on_its_cell():
    """At stride 8 a zero-size roi at ((c + 0.5) * 8, (r + 0.5) * 8) reads cell (r, c) (up to rounding)."""
    f = ramp()
    rois = torch.tensor([[0, (c + 0.5) * 8, (r + 0.5) * 8, 0, 0, 0.4] for r in range(6) for c in range(8)])
    out = rotated_roi_align(f, rois, 1, spatial_scale=1 / 8, sampling_ratio=1)
    assert torch.allclose(out.reshape(6, 8), f[0, 0], atol=1e-12, rtol=0)


def test_patch_corner_p0_is_top_left():
    """Column 0 / row 0 is the corner p0 of grasp.to_corners (opening edge p0 -> p1), at any angle."""
    g = np.array([[20.0, 18.0, 12.0, 6.0, 0.9]])
    p0 = to_corners(g)[0, 0]
    f = torch.zeros(1, 1, 40, 40, dtype=torch.float64)
    f[0, 0, int(round(p0[1] - 0.5)), int(round(p0[0] - 0.5))] = 1.0  # the cell whose centre is nearest p0
    out = rotated_roi_align(f, torch.tensor([[0, *g[0]]]), (6, 6), spatial_scale=1, sampling_ratio=1)[0, 0]
    assert np.unravel_index(int(out.argmax()), out.shape) == (0, 0)


@given(x=st.floats(-10, 60), y=st.floats(-10, 60), w=st.floats(0, 40), h=st.floats(0, 40),
       theta=st.floats(-4, 4))
@settings(max_examples=60)
def test_theta_plus_pi_turns_the_patch_by_180_degrees(x, y, w, h, theta):
    """A grasp's two orientations (theta, theta + pi) sample the same patch, turned around."""
    features = torch.randn(1, 2, 6, 7, generator=torch.Generator().manual_seed(5), dtype=torch.float64)
    a = rotated_roi_align(features, torch.tensor([[0, x, y, w, h, theta]], dtype=torch.float64), (3, 4))
    b = rotated_roi_align(features, torch.tensor([[0, x, y, w, h, theta + math.pi]], dtype=torch.float64), (3, 4))
    assert torch.allclose(b, a.flip(-1, -2), atol=1e-9)


@given(x=st.floats(-10, 60), y=st.floats(-10, 60), w=st.floats(0, 40), h=st.floats(0, 40),
       theta=st.floats(-4, 4))
@settings(max_examples=60)
def test_same_rectangle_described_a_quarter_turn_on(x, y, w, h, theta):
    """[x, y, h, w, theta + pi/2] is the rectangle [x, y, w, h, theta]: its patch is that one turned by 90 degrees.

    The new opening is -v, the new jaw u, so out'[i', j'] = out[oh - 1 - j', i'], i.e. rot90 by -1.
    """
    features = torch.randn(1, 2, 6, 7, generator=torch.Generator().manual_seed(6), dtype=torch.float64)
    a = rotated_roi_align(features, torch.tensor([[0, x, y, w, h, theta]], dtype=torch.float64), (3, 4))
    b = rotated_roi_align(features, torch.tensor([[0, x, y, h, w, theta + math.pi / 2]], dtype=torch.float64),
                          (4, 3))
    assert torch.allclose(b, torch.rot90(a, -1, dims=(-2, -1)), atol=1e-9)


def test_batch_index_picks_the_image():
    """Three constant images 1, 2, 3; rois in mixed order read their own image and keep their order."""
    features = torch.arange(1.0, 4.0).reshape(3, 1, 1, 1).expand(3, 2, 5, 5).contiguous()
    rois = torch.tensor([[2, 20, 20, 8, 8, 0.3], [0, 20, 20, 8, 8, 1.0], [2, 16, 24, 4, 4, -0.5],
                         [1, 20, 20, 8, 8, 0.0]])
    out = rotated_roi_align(features, rois, (2, 2))
    assert torch.equal(out[:, 0, 0, 0], torch.tensor([3.0, 1.0, 3.0, 2.0]))
    assert torch.equal(out, rotated_roi_align_reference(features, rois, (2, 2)).float())


def test_zero_outside_the_map():
    """Off the map the features are zero: a sample half a cell out gets half the edge value, one far out 0."""
    f = torch.ones(1, 1, 4, 4, dtype=torch.float64)
    rois = torch.tensor([[0, 0, 16, 0, 0, 0.0],  # image x = 0 -> feature x = -0.5: half of cell 0
                         [0, -8, 16, 0, 0, 0.0],  # feature x = -1.5: nothing
                         [0, 100, 100, 10, 10, 0.3]], dtype=torch.float64)
    for fn in (rotated_roi_align, rotated_roi_align_reference):
        out = fn(f, rois, 1, spatial_scale=1 / 8, sampling_ratio=1)
        assert out.flatten().tolist() == [0.5, 0.0, 0.0]


def test_no_rois():
    out = rotated_roi_align(torch.zeros(2, 3, 4, 4), torch.zeros(0, 6), (7, 7))
    assert out.shape == (0, 3, 7, 7)
    assert rotated_roi_align_reference(torch.zeros(2, 3, 4, 4), torch.zeros(0, 6), 7).shape == (0, 3, 7, 7)


def test_accepts_a_numpy_array_of_rois():
    f = ramp(dtype=torch.float32)
    out = rotated_roi_align(f, np.array([[0, 4, 3, 4, 2, 0.0]]), (2, 2), spatial_scale=1)
    assert out.dtype == torch.float32 and out.shape == (1, 1, 2, 2)


@pytest.mark.parametrize("rois, match", [
    (torch.zeros(3, 5), r"^rois: expected a \(K, 6\)"),
    (torch.zeros(6), r"^rois: expected a \(K, 6\)"),
    ("rois", r"^rois: "),
    (torch.tensor([[0, 1, 1, 2, 2, float("nan")]]), r"^rois: contains NaN"),
    (torch.tensor([[2, 1, 1, 2, 2, 0.0]]), r"^rois: row 0 has batch_index 2; expected an integer in \[0, 2\)"),
    (torch.tensor([[0, 1, 1, 2, 2, 0.0], [0.5, 1, 1, 2, 2, 0.0]]), r"^rois: row 1 has batch_index 0.5"),
    (torch.tensor([[-1, 1, 1, 2, 2, 0.0]]), r"^rois: row 0 has batch_index -1"),
    (torch.tensor([[0, 1, 1, -2, 2, 0.0]]), r"^rois: row 0 has w = -2, h = 2; both must be >= 0"),
])
@pytest.mark.parametrize("fn", [rotated_roi_align, rotated_roi_align_reference])
def test_bad_rois_raise(fn, rois, match):
    with pytest.raises(ValueError, match=match):
        fn(torch.zeros(2, 3, 4, 4), rois)


@pytest.mark.parametrize("kwargs, match", [
    (dict(features=torch.zeros(3, 4, 4)), r"^features: expected a \(B, C, Hf, Wf\)"),
    (dict(features=torch.zeros(1, 3, 4, 4, dtype=torch.int64)), r"^features: "),
    (dict(output_size=0), r"^output_size: "),
    (dict(output_size=(7, 7, 7)), r"^output_size: "),
    (dict(output_size=(7, 2.5)), r"^output_size: "),
    (dict(spatial_scale=0), r"^spatial_scale: "),
    (dict(spatial_scale=float("inf")), r"^spatial_scale: "),
    (dict(sampling_ratio=0), r"^sampling_ratio: "),
])
def test_bad_options_raise(kwargs, match):
    args = dict(features=torch.zeros(1, 3, 4, 4), rois=torch.tensor([[0, 8, 8, 4, 4, 0.0]]))
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        rotated_roi_align(**args)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_matches_cpu():
    """Training accepts --device cuda: the same rois on the GPU give the CPU's patches and gradients."""
    features, rois = random_case(7)
    f_cpu, f_gpu = features.clone().requires_grad_(True), features.cuda().requires_grad_(True)
    a, b = rotated_roi_align(f_cpu, rois, (3, 3)), rotated_roi_align(f_gpu, rois.cuda(), (3, 3))
    assert b.device.type == "cuda"
    assert torch.allclose(a, b.cpu(), atol=1e-10)
    a.sum().backward()
    b.sum().backward()
    assert torch.allclose(f_cpu.grad, f_gpu.grad.cpu(), atol=1e-10)
