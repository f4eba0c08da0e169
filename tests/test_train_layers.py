"""The shared layers: attention points find blobs, heatmaps peak on points, the softmax transformation round-trips."""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torch import nn

from train.layers import (
    ConvTranspose2dAsConv,
    FlatLSTM,
    HierarchicalLSTM,
    InverseSpatialSoftmax,
    SoftmaxTransform,
    SpatialSoftmax,
)


def _blob_maps(height: int, width: int, centres: list[tuple[float, float]], sigma_px: float = 1.5) -> torch.Tensor:
    rows = torch.arange(height, dtype=torch.float32)[:, None]
    cols = torch.arange(width, dtype=torch.float32)[None, :]
    maps = [torch.exp(-((cols - c) ** 2 + (rows - r) ** 2) / (2 * sigma_px**2)) for c, r in centres]
    return torch.stack(maps)[None] * 5.0 + 0.01 * torch.randn(1, len(centres), height, width,
                                                              generator=torch.Generator().manual_seed(0))


def test_spatial_softmax_puts_each_point_on_its_feature_maps_blob():
    height, width = 36, 61
    centres = [(10.0, 5.0), (50.0, 30.0), (30.5, 17.0)]  # (column, row) in pixels
    points = SpatialSoftmax(temperature=0.05)(_blob_maps(height, width, centres))
    assert points.shape == (1, 3, 2)
    for k, (col, row) in enumerate(centres):
        assert points[0, k, 0].item() * (width - 1) == pytest.approx(col, abs=0.3)
        assert points[0, k, 1].item() * (height - 1) == pytest.approx(row, abs=0.3)


def test_a_high_temperature_spreads_the_point_to_the_map_centre():
    points = SpatialSoftmax(temperature=1e3)(_blob_maps(20, 30, [(2.0, 2.0)]))
    assert points[0, 0].tolist() == pytest.approx([0.5, 0.5], abs=0.01)


def test_heatmaps_peak_at_their_points_with_value_one():
    points = torch.tensor([[[0.2, 0.7], [0.9, 0.1]]])
    maps = InverseSpatialSoftmax(41, 66, sigma=0.05)(points)
    assert maps.shape == (1, 2, 41, 66)
    for k in range(2):
        row, col = divmod(int(maps[0, k].argmax()), 66)
        assert col / 65 == pytest.approx(points[0, k, 0].item(), abs=0.5 / 65)
        assert row / 40 == pytest.approx(points[0, k, 1].item(), abs=0.5 / 40)
        # the nearest pixel centre is at most half a pixel off each way
        assert 1.0 >= maps[0, k].max().item() >= math.exp(-((0.5 / 65) ** 2 + (0.5 / 40) ** 2) / (2 * 0.05**2))


def test_spatial_softmax_of_heatmaps_gives_back_their_points():
    points = torch.tensor([[[0.3, 0.4], [0.6, 0.8]]])
    maps = InverseSpatialSoftmax(40, 65, sigma=0.03)(points)
    assert SpatialSoftmax(temperature=0.02)(maps) == pytest.approx(points, abs=0.01)


def test_softmax_transformation_round_trip_is_within_half_a_bin_over_the_whole_range_edges_included():
    low, high = torch.tensor([-0.45, 0.02, 0.0]), torch.tensor([0.15, 0.40, 1.0])
    transform = SoftmaxTransform(low, high, bins=2000)
    grid = torch.linspace(0.0, 1.0, 2 * 1999 + 1)[:, None]  # every bin centre and every midpoint (the worst case)
    values = low + (high - low) * grid
    decoded = transform.decode(transform.encode(values))
    error_in_bins = ((decoded - values).abs() / transform.bin_width).max().item()
    assert error_in_bins <= 0.5
    assert transform.decode(transform.encode(low[None]))[0] == pytest.approx(low, abs=1e-6)
    assert transform.decode(transform.encode(high[None]))[0] == pytest.approx(high, abs=1e-6)


@settings(max_examples=40, deadline=None)
@given(bins=st.integers(2, 3000), sigma=st.floats(0.2, 40.0), where=st.floats(0.0, 1.0))
def test_softmax_transformation_round_trip_holds_for_any_bins_and_width(bins, sigma, where):
    transform = SoftmaxTransform(torch.tensor([-1.0]), torch.tensor([2.0]), bins=bins, sigma_bins=sigma)
    value = torch.tensor([[-1.0 + 3.0 * where]])
    decoded = transform.decode(transform.encode(value))
    assert (decoded - value).abs().item() <= 0.5 * transform.bin_width.item() * (1 + 1e-4)


def test_softmax_transformation_encodes_a_distribution_peaked_at_the_value():
    transform = SoftmaxTransform(torch.tensor([0.0]), torch.tensor([1.0]), bins=101, sigma_bins=4.0)
    p = transform.encode(torch.tensor([[0.3]]))
    assert p.sum().item() == pytest.approx(1.0, abs=1e-6)
    assert int(p.argmax()) == 30
    assert p[0, 0, 26].item() == pytest.approx(p[0, 0, 34].item(), rel=1e-4)  # symmetric about the value


def test_two_modes_decode_to_one_of_them_not_their_mean():
    transform = SoftmaxTransform(torch.tensor([0.0]), torch.tensor([1.0]), bins=1001)
    mixture = 0.55 * transform.encode(torch.tensor([[0.2]])) + 0.45 * transform.encode(torch.tensor([[0.8]]))
    assert transform.decode(mixture).item() == pytest.approx(0.2, abs=1e-3)


def test_the_fit_decode_round_trips_wide_gaussians_within_half_a_bin_edges_included():
    low, high = torch.tensor([-0.4, 0.0]), torch.tensor([0.23, 1.0])
    transform = SoftmaxTransform(low, high, bins=2000, sigma_bins=500.0)  # paper 000's 0.25 of the range
    values = low + (high - low) * torch.linspace(0.0, 1.0, 401)[:, None]
    decoded = transform.decode_fit(transform.encode(values))
    assert ((decoded - values).abs() / transform.bin_width).max().item() <= 0.5 + 1e-3


def test_on_a_wide_gaussian_with_noisy_logits_the_fit_stays_within_a_bin_where_the_peak_wanders():
    torch.manual_seed(0)
    transform = SoftmaxTransform(torch.tensor([0.0]), torch.tensor([1.0]), bins=2000, sigma_bins=500.0)
    values = torch.rand(200, 1) * 0.8 + 0.1
    target = transform.encode(values)
    noisy = torch.softmax(torch.log(target) + 0.01 * torch.randn_like(target), dim=-1)  # 1 % of a logit
    fit_bins = ((transform.decode_fit(noisy) - values).abs() / transform.bin_width).max().item()
    mode_bins = ((transform.decode(noisy) - values).abs() / transform.bin_width).max().item()
    assert fit_bins <= 1.0 and mode_bins > 20.0


def test_values_outside_the_range_are_clipped_to_its_edges():
    transform = SoftmaxTransform(torch.tensor([0.0]), torch.tensor([1.0]), bins=50)
    assert transform.decode(transform.encode(torch.tensor([[1.7], [-3.0]]))).flatten().tolist() == \
        pytest.approx([1.0, 0.0], abs=1e-6)


def test_hierarchical_lstm_feeds_the_union_output_back_into_every_modality():
    torch.manual_seed(0)
    lstm = HierarchicalLSTM([10, 3], [50, 50], 20)
    state = lstm.initial_state(2)
    outputs, state = lstm([torch.randn(2, 10), torch.randn(2, 3)], state)
    assert [o.shape for o in outputs] == [(2, 50), (2, 50)] and state[-1][0].shape == (2, 20)
    # the pose input reaches the point LSTM's output only through the union, one step later
    x_pt, x_pose = torch.randn(2, 10), torch.randn(2, 3, requires_grad=True)
    first, state2 = lstm([x_pt, x_pose], lstm.initial_state(2))
    assert torch.autograd.grad(first[0].sum(), x_pose, allow_unused=True)[0] is None
    second, _ = lstm([x_pt, torch.zeros(2, 3)], state2)
    assert torch.autograd.grad(second[0].sum(), x_pose)[0].abs().sum() > 0


def test_flat_lstm_shares_one_state_over_all_modalities():
    lstm = FlatLSTM([10, 3], 100)
    outputs, state = lstm([torch.randn(4, 10), torch.randn(4, 3)], lstm.initial_state(4))
    assert outputs[0] is outputs[1] and outputs[0].shape == (4, 100) and len(state) == 1


@pytest.mark.parametrize(("kernel", "padding"), [(3, 1), (3, 0), (5, 2), (1, 0)])
def test_transposed_convolution_as_a_convolution_computes_what_conv_transpose2d_does(kernel, padding):
    """Same parameters (a checkpoint of nn.ConvTranspose2d loads), the same outputs and gradients, in float64."""
    torch.manual_seed(0)
    reference = nn.ConvTranspose2d(5, 7, kernel, padding=padding).double()
    layer = ConvTranspose2dAsConv(5, 7, kernel, padding=padding).double()
    layer.load_state_dict(reference.state_dict(), strict=True)
    x = torch.randn(2, 5, 9, 11, dtype=torch.float64, requires_grad=True)
    outputs = [module(x) for module in (reference, layer)]
    grads = [torch.autograd.grad(y.pow(2).sum(), [x, m.weight, m.bias])
             for y, m in zip(outputs, (reference, layer), strict=True)]
    assert outputs[1].shape == outputs[0].shape and torch.allclose(outputs[1], outputs[0], rtol=1e-12, atol=1e-12)
    assert all(torch.allclose(a, b, rtol=1e-12, atol=1e-12) for a, b in zip(*grads, strict=True))


def test_transposed_convolution_as_a_convolution_refuses_padding_beyond_the_kernel():
    with pytest.raises(ValueError, match="padding 2"):
        ConvTranspose2dAsConv(3, 4, 2, padding=2)
