"""Both elevation maps of every env (the critic's clean one and the actor's noisy one) in two warp passes.

:class:`FusedMapSampler` computes what the torch reference computes (``ElevationMapSampler.sample`` for the
clean map, ``sample_noisy_map`` with :class:`~deltaloco.maps.noise.MapNoise` for the noisy one), with one
thread per (env, cell) instead of a few dozen torch kernels over ``(N, H, W)`` tensors, and writes the
``(H, W, 3)`` points straight into the observation rows. Pass 1 samples the clean point and the noisy
height (shifted query, offsets, drift, Gaussian noise, spikes, missing cells as NaN); pass 2 fills the
missing cells (3 x 3 valid-neighbour mean, else the map's valid mean) and writes the noisy point.

The random numbers are torch's, drawn in the reference's order (``normal_``/``uniform_`` into fixed
buffers, which give the same numbers as ``randn_like``/``rand_like``), so with the same seed both paths
see the same noise and agree to float32 rounding (tests/maps/test_fused.py). No host sync; every buffer
is allocated once, so the sampler can run inside a captured CUDA graph (on cuda its kernels go on torch's
current stream).
"""

from __future__ import annotations

import torch
import warp as wp

from deltaloco.maps import kernels as K
from deltaloco.maps.elevation import ElevationMapSampler
from deltaloco.maps.noise import MapNoise
from deltaloco.warp_streams import warp_stream


class FusedMapSampler:
    """Clean and noisy ``(N, H, W, 3)`` maps of :class:`ElevationMapSampler` ``sampler`` under ``noise``.

    Args:
        sampler: the map geometry (rows, cols, lengths, frame choice).
        noise: the actor's map noise; its per-env state (offsets, drift) is read at every call.
        heights: ``(ny, nx)`` terrain heights [m], ``heights[i, j]`` at world ``(x0 + j res, y0 + i res)``.
        resolution: grid spacing [m]; origin: world ``(x0, y0)`` of ``heights[0, 0]`` [m].
    """

    def __init__(
        self,
        *,
        sampler: ElevationMapSampler,
        noise: MapNoise,
        heights: torch.Tensor,
        resolution: float,
        origin: tuple[float, float],
    ) -> None:
        if heights.ndim != 2 or min(heights.shape) < 2:
            raise ValueError(f"heights must be (ny, nx) with ny, nx >= 2, got shape {tuple(heights.shape)}")
        if not resolution > 0.0:
            raise ValueError(f"resolution must be > 0 [m], got {resolution}")
        if noise.device != sampler.device:
            raise ValueError(f"sampler on {sampler.device} but noise on {noise.device}")
        self.sampler, self.noise = sampler, noise
        self.device = sampler.device
        self.ny, self.nx = (int(v) for v in heights.shape)
        self.resolution = float(resolution)
        self.origin = (float(origin[0]), float(origin[1]))
        wp.init()
        self.wp_device = wp.get_device(str(self.device))
        d, n, hw = self.device, noise.num_envs, sampler.num_cells
        self._heights = heights.to(d, torch.float32).reshape(-1).contiguous()
        self._offsets = sampler.offsets.reshape(hw, 2).contiguous()
        self.clean_heights = torch.zeros(n, sampler.rows, sampler.cols, device=d)
        """``(N, H, W)`` [m] terrain heights under the clean map's cells, from the latest :meth:`sample`."""
        self._noisy_heights = torch.zeros(n, hw, device=d)

        def draws(enabled: bool) -> torch.Tensor:
            return torch.zeros(n, hw, device=d) if enabled else torch.zeros(1, 1, device=d)

        self._gauss = draws(noise.height_std > 0.0)
        self._u_spike, self._u_sign, self._u_mag = (draws(noise.spike_prob > 0.0) for _ in range(3))
        self._u_missing = draws(noise.missing_prob > 0.0)
        self._views: dict[tuple, wp.array] = {}

    def _wp(self, t: torch.Tensor) -> wp.array:
        """A (cached) warp view of ``t``; the tensors passed are the env's fixed buffers."""
        key = (t.data_ptr(), tuple(t.shape), tuple(t.stride()), t.dtype)
        view = self._views.get(key)
        if view is None:
            view = self._views[key] = wp.from_torch(t)
        return view

    def _draw(self) -> None:
        """The reference's random numbers, in its order (``MapNoise.perturb_heights``)."""
        nz = self.noise
        if nz.height_std > 0.0:
            self._gauss.normal_()
        if nz.spike_prob > 0.0:
            for u in (self._u_spike, self._u_sign, self._u_mag):
                u.uniform_()
        if nz.missing_prob > 0.0:
            self._u_missing.uniform_()

    def sample(
        self,
        base_pos: torch.Tensor,
        base_quat: torch.Tensor,
        *,
        clean_out: torch.Tensor,
        noisy_out: torch.Tensor,
        col: int,
    ) -> None:
        """Write both maps of ``base_pos (N, 3)`` [m], ``base_quat (N, 4)`` (x, y, z, w) into observation rows.

        Cell ``k = i W + j`` goes to ``clean_out[:, col + 3k : col + 3k + 3]`` (clean, base frame) and the same
        columns of ``noisy_out`` (noisy); both are ``(N, >= col + 3 H W)`` float32. Also updates
        :attr:`clean_heights`.
        """
        n, hw = self.noise.num_envs, self.sampler.num_cells
        for name, t in (("clean_out", clean_out), ("noisy_out", noisy_out)):
            if t.dim() != 2 or t.shape[0] != n or t.shape[1] < col + 3 * hw or t.dtype != torch.float32:
                raise ValueError(
                    f"{name} must be float32 (N={n}, >= {col + 3 * hw}), got {t.dtype} {tuple(t.shape)}"
                )
        self._draw()
        nz, full = self.noise, int(self.sampler.full_orientation)
        pos, quat = self._wp(base_pos), self._wp(base_quat)
        offsets = self._wp(self._offsets)
        noisy_h = self._wp(self._noisy_heights)
        stream = warp_stream(self.device)
        wp.launch(
            K.sample_maps_kernel,
            dim=(n, hw),
            inputs=[
                self._wp(self._heights),
                self.nx,
                self.ny,
                self.origin[0],
                self.origin[1],
                self.resolution,
                pos,
                quat,
                offsets,
                full,
                self._wp(nz.offset_xy),
                self._wp(nz.drift_xy),
                self._wp(nz.offset_z),
                self._wp(nz.drift_z),
                nz.height_std,
                self._wp(self._gauss),
                nz.spike_prob,
                nz.spike_height,
                self._wp(self._u_spike),
                self._wp(self._u_sign),
                self._wp(self._u_mag),
                nz.missing_prob,
                self._wp(self._u_missing),
            ],
            outputs=[self._wp(clean_out), int(col), self._wp(self.clean_heights.view(n, hw)), noisy_h],
            device=self.wp_device,
            stream=stream,
        )
        wp.launch(
            K.fill_noisy_map_kernel,
            dim=(n, hw),
            inputs=[pos, quat, offsets, full, self.sampler.rows, self.sampler.cols, noisy_h],
            outputs=[self._wp(noisy_out), int(col)],
            device=self.wp_device,
            stream=stream,
        )
