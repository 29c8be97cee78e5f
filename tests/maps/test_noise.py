import pytest
import torch

from deltaloco.maps import ElevationMapSampler, MapNoise, fill_missing, sample_noisy_map

N, H, W = 64, 26, 16


def _state(n: int = N):
    base = torch.zeros(n, 3)
    base[:, 2] = 0.5
    quat = torch.zeros(n, 4)
    quat[:, 3] = 1.0
    return base, quat


def test_height_noise_std_and_offsets_per_episode():
    torch.manual_seed(0)
    noise = MapNoise(num_envs=N, height_std=0.02, offset_z_std=0.05)
    noise.reset(torch.ones(N, dtype=torch.bool))
    clean = torch.zeros(N, H, W)
    a = noise.perturb_heights(clean)
    b = noise.perturb_heights(clean)
    per_env = a.mean(dim=(1, 2))
    # Per-episode offset: the per-env mean is constant across steps, its spread ~ offset_z_std.
    assert torch.allclose(per_env, b.mean(dim=(1, 2)), atol=0.01)
    assert 0.035 < float(per_env.std()) < 0.065
    resid = a - per_env[:, None, None]
    assert abs(float(resid.std()) - 0.02) < 0.002
    # Resetting half of the envs redraws only their offsets.
    old = noise.offset_z.clone()
    mask = torch.arange(N) < N // 2
    noise.reset(mask)
    assert torch.equal(noise.offset_z[~mask], old[~mask])
    assert not torch.equal(noise.offset_z[mask], old[mask])


def test_xy_offset_shifts_measurement_not_cell_position():
    torch.manual_seed(1)
    sampler = ElevationMapSampler(rows=H, cols=W, length_x=2.0, length_y=1.2)
    noise = MapNoise(num_envs=N, offset_xy_std=0.03)
    noise.reset(torch.ones(N, dtype=torch.bool))
    slope = lambda xy: 0.5 * xy[..., 0]  # noqa: E731
    base, quat = _state()
    clean, _, _ = sampler.sample(slope, base, quat)
    noisy = sample_noisy_map(sampler, noise, slope, base, quat)
    assert torch.allclose(noisy[..., :2], clean[..., :2])
    dz = (noisy[..., 2] - clean[..., 2]).mean(dim=(1, 2))
    assert torch.allclose(dz, 0.5 * noise.offset_xy[:, 0], atol=1e-5)


def test_drift_is_bounded_random_walk_and_reset_to_zero():
    torch.manual_seed(2)
    noise = MapNoise(num_envs=N, drift_xy_rate=0.1, drift_z_rate=0.1, drift_xy_max=0.04, drift_z_max=0.03)
    for _ in range(200):
        noise.advance(0.01)
    assert float(noise.drift_xy.abs().max()) <= 0.04 + 1e-7
    assert float(noise.drift_z.abs().max()) <= 0.03 + 1e-7
    assert float(noise.drift_z.abs().mean()) > 0.005
    noise.reset(torch.ones(N, dtype=torch.bool))
    assert float(noise.drift_xy.abs().max()) == 0.0


def test_spike_rate_and_magnitude():
    torch.manual_seed(3)
    noise = MapNoise(num_envs=N, spike_prob=0.05, spike_height=0.4)
    out = noise.perturb_heights(torch.zeros(N, H, W))
    spiked = out.abs() > 0
    assert abs(float(spiked.float().mean()) - 0.05) < 0.01
    assert float(out.abs()[spiked].min()) >= 0.2 - 1e-6 and float(out.abs().max()) <= 0.4 + 1e-6


def test_missing_cells_filled_by_neighbours_without_nan():
    torch.manual_seed(4)
    noise = MapNoise(num_envs=N, missing_prob=0.1)
    x = torch.linspace(0, 1, W)[None, None, :].expand(N, H, W)
    out = noise.perturb_heights(x.clone())
    assert not torch.isnan(out).any()
    changed = (out - x).abs() > 1e-6
    # Interior cells of a linear ramp with a symmetric valid neighbourhood are filled exactly, so the
    # fraction changed stays below the missing rate.
    assert 0.0 < float(changed.float().mean()) < 0.1


def test_fill_missing_rules():
    h = torch.tensor([[[1.0, 2.0, 3.0], [4.0, float("nan"), 6.0], [7.0, 8.0, 9.0]]])
    assert float(fill_missing(h)[0, 1, 1]) == pytest.approx(5.0)
    lonely = torch.full((1, 5, 5), float("nan"))
    lonely[0, 0, 0] = 2.0
    lonely[0, 0, 1] = 4.0
    filled = fill_missing(lonely)
    assert float(filled[0, 4, 4]) == pytest.approx(3.0)  # no valid neighbour: map mean
    assert float(filled[0, 1, 1]) == pytest.approx(3.0)  # neighbour mean
    assert float(filled[0, 0, 0]) == 2.0


def test_invalid_params_raise():
    with pytest.raises(ValueError, match="probability"):
        MapNoise(num_envs=2, spike_prob=1.5)
    with pytest.raises(ValueError, match="height_std"):
        MapNoise(num_envs=2, height_std=-0.1)
