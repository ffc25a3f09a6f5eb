"""The sampling arithmetic of the ONNX Runtime backend in numpy, so inference needs no torch.

Why: the graphs run in ONNX Runtime, but x_T (a seeded ``torch.randn``) and the multi-step DDIM
update (diffusers' ``DDIMScheduler.step``) were torch code, which made every robot computer install
torch (754 MB) and map libtorch (~200 MB resident) to run float32 graphs. These are replicas, bit
for bit on x86-64 CPUs with AVX2 + FMA (torch's vectorised ``normal_fill``, which its AVX2 and
AVX512 kernels share); ``test/packaging/test_inference_without_torch.py`` holds them to torch and
diffusers:

- :func:`torch_randn`: ``torch.randn(shape, generator=torch.Generator().manual_seed(seed))``:
  MT19937 (numpy's, seeded like torch's), 24-bit uniforms, Box-Muller over blocks of 16 with the
  Cephes ``log256_ps`` / ``sincos256_ps`` polynomials torch uses (``avx_mathfun.h``), with the
  multiply-adds the compiler fuses.
- :class:`DDIM`: ``DDIMScheduler`` (eta 0) from its ``scheduler_config.json``: betas, zero-SNR
  rescale, ``alphas_cumprod`` (cumprod accumulated in float64 as torch does), timesteps, one step.
- :func:`ensemble_mean_std`: the ensemble's mean (float32 sum / K) and population std (float64, as
  torch's Welford).

On a CPU without AVX2 torch itself draws another x_T (its scalar kernel, ~1e-6 apart); this module
always draws the AVX2 one.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from radarsfd_core.errors import CheckpointError, ConfigError
from radarsfd_core.model.pipelines.pipeline_config import zero_initial_latents

__all__ = ["DDIM", "ensemble_mean_std", "initial_latents", "torch_randn"]

_F32 = np.float32
_F64 = np.float64


def _fma(a: Any, b: Any, c: Any) -> np.ndarray:
    """float32 fused multiply-add: the product of two float32 is exact in float64, one rounding after."""
    return (np.asarray(a, _F64) * np.asarray(b, _F64) + np.asarray(c, _F64)).astype(_F32)


def _log_ps(x: np.ndarray) -> np.ndarray:
    """``log256_ps`` of avx_mathfun (Cephes logf) on float32 in (0, 1]."""
    bits = np.ascontiguousarray(x, _F32).view(np.int32)
    e = ((bits >> 23) - 0x7F).astype(_F32) + _F32(1)
    x = ((bits & ~0x7F800000) | np.int32(0x3F000000)).view(_F32)
    mask = x < _F32(0.707106781186547524)
    tmp = np.where(mask, x, _F32(0))
    x = x - _F32(1)
    e = e - np.where(mask, _F32(1), _F32(0))
    x = x + tmp
    z = x * x
    y = np.full_like(x, _F32(7.0376836292e-2))
    for p in (-1.1514610310e-1, 1.1676998740e-1, -1.2420140846e-1, 1.4249322787e-1, -1.6668057665e-1,
              2.0000714765e-1, -2.4999993993e-1, 3.3333331174e-1):
        y = _fma(y, x, _F32(p))
    y = y * x
    y = _fma(y, z, e * _F32(-2.12194440e-4))
    y = _fma(z, _F32(-0.5), y)
    x = x + y
    return _fma(e, _F32(0.693359375), x)


def _sincos_ps(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``sincos256_ps`` of avx_mathfun (Cephes sinf / cosf) on float32."""
    x = np.asarray(x, _F32)
    sign_sin = x.view(np.int32) & np.int32(-0x80000000)
    xa = np.abs(x)
    j = (xa * _F32(1.27323954473516)).astype(np.int32)  # cvttps: truncation
    j = (j + 1) & ~1
    y = j.astype(_F32)
    poly_mask = (j & 2) == 0
    sign_sin = sign_sin ^ ((j & 4) << 29)
    sign_cos = (~(j - 2) & 4) << 29
    for dp in (-0.78515625, -2.4187564849853515625e-4, -3.77489497744594108e-8):
        xa = _fma(y, _F32(dp), xa)
    z = xa * xa
    yc = np.full_like(z, _F32(2.443315711809948e-5))
    yc = _fma(yc, z, _F32(-1.388731625493765e-3))
    yc = _fma(yc, z, _F32(4.166664568298827e-2))
    yc = yc * z
    yc = _fma(yc, z, -(z * _F32(0.5)))
    yc = yc + _F32(1)
    ys = np.full_like(z, _F32(-1.9515295891e-4))
    ys = _fma(ys, z, _F32(8.3321608736e-3))
    ys = _fma(ys, z, _F32(-1.6666654611e-1))
    ys = ys * z
    ys = _fma(ys, xa, xa)
    sin1, sin2 = np.where(poly_mask, _F32(0), yc), np.where(poly_mask, ys, _F32(0))
    s = sin1 + sin2
    c = (ys - sin2) + (yc - sin1)
    return (s.view(np.int32) ^ sign_sin).view(_F32), (c.view(np.int32) ^ sign_cos).view(_F32)


def _box_muller_16(u: np.ndarray) -> np.ndarray:
    """torch's ``normal_fill_16_AVX2`` on rows of 16 uniforms: 8 (radius, angle) pairs -> 16 normals."""
    u1, u2 = _F32(1) - u[:, :8], u[:, 8:]
    radius = np.sqrt(_F32(-2) * _log_ps(u1))
    sin, cos = _sincos_ps(_F32(2.0 * np.pi) * u2)
    return np.concatenate([radius * cos, radius * sin], axis=1)


def torch_randn(shape: tuple[int, ...], seed: int) -> np.ndarray:
    """float32 ``torch.randn(shape, generator=torch.Generator('cpu').manual_seed(seed))`` without torch
    (at least 16 values: the latents are thousands; torch draws fewer with another kernel)."""
    n = int(np.prod(shape))
    if n < 16:
        raise ValueError(f"torch_randn: {n} values; the vectorised kernel replicated here needs >= 16")
    bits = np.random.MT19937()
    bits._legacy_seeding(int(seed) & 0xFFFFFFFF)  # init_genrand, as torch's mt19937(seed)

    def uniforms(m: int) -> np.ndarray:
        raw = bits.random_raw(m).astype(np.uint32)
        return (raw & np.uint32(0xFFFFFF)).astype(_F32) * _F32(2.0 ** -24)

    data = uniforms(n)
    full = n // 16 * 16
    out = np.empty(n, _F32)
    out[:full] = _box_muller_16(data[:full].reshape(-1, 16)).reshape(-1)
    if n % 16:  # torch redraws the last 16 values
        out[n - 16:] = _box_muller_16(uniforms(16)[None])[0]
    return out.reshape(shape)


def initial_latents(config: Any, shape: tuple[int, ...], seed: int | None, samples: int = 1) -> np.ndarray:
    """x_T as :func:`radarsfd_core.model.pipelines.pipeline_config.initial_latents` draws it (zeros
    for a regressor or ``init_noise: zero`` with one sample, else seeded gaussian), in numpy."""
    if zero_initial_latents(config, samples):
        return np.zeros(shape, _F32)
    if seed is None:  # unseeded, as torch's default generator: any gaussian draw
        return np.random.default_rng().standard_normal(shape, dtype=_F32)
    return torch_randn(shape, seed)


def _torch_linspace(start: float, end: float, steps: int) -> np.ndarray:
    """float32 ``torch.linspace`` on CPU: from both ends towards the middle, with fused multiply-adds."""
    start32, end32 = _F32(start), _F32(end)
    step = (end32 - start32) / _F32(steps - 1)
    idx = np.arange(steps)
    lo = _fma(step, idx.astype(_F32), start32)
    hi = _fma(-step, (steps - 1 - idx).astype(_F32), end32)
    return np.where(idx < steps // 2, lo, hi).astype(_F32)


def _cumprod(x: np.ndarray) -> np.ndarray:
    """torch's float32 cumprod (accumulated in float64)."""
    return np.cumprod(x.astype(_F64)).astype(_F32)


class DDIM:
    """diffusers' ``DDIMScheduler`` with eta 0, from a ``scheduler_config.json`` dict, in numpy.

    Raises:
        CheckpointError: a schedule this replica does not cover (it covers the product's: linear /
            scaled_linear betas, optional zero-SNR rescale, the three spacings, no thresholding).
    """

    def __init__(self, config: dict[str, Any]):
        self.config = dict(config)
        c = self.config
        n = int(c.get("num_train_timesteps", 1000))
        schedule = c.get("beta_schedule", "linear")
        if c.get("trained_betas") is not None or c.get("thresholding", False):
            raise CheckpointError("scheduler: trained_betas / thresholding are not supported without torch")
        b0, b1 = float(c.get("beta_start", 0.0001)), float(c.get("beta_end", 0.02))
        if schedule == "linear":
            betas = _torch_linspace(b0, b1, n)
        elif schedule == "scaled_linear":
            betas = _torch_linspace(b0 ** 0.5, b1 ** 0.5, n) ** 2
        else:
            raise CheckpointError(f"scheduler: beta_schedule {schedule!r} is not supported without torch")
        if c.get("rescale_betas_zero_snr", False):
            betas = self._rescale_zero_terminal_snr(betas)
        self.alphas_cumprod = _cumprod(_F32(1) - betas)
        self.final_alpha_cumprod = _F32(1) if c.get("set_alpha_to_one", True) else self.alphas_cumprod[0]
        self.num_train_timesteps = n
        self.num_inference_steps: int | None = None
        self.timesteps = np.arange(n)[::-1].astype(np.int64)

    @staticmethod
    def _rescale_zero_terminal_snr(betas: np.ndarray) -> np.ndarray:
        sqrt_bar = np.sqrt(_cumprod(_F32(1) - betas))
        first, last = sqrt_bar[0], sqrt_bar[-1]
        sqrt_bar = sqrt_bar - last
        sqrt_bar = sqrt_bar * (first / (first - last))
        bar = sqrt_bar * sqrt_bar
        alphas = np.concatenate([bar[:1], bar[1:] / bar[:-1]])
        return (_F32(1) - alphas).astype(_F32)

    def set_timesteps(self, steps: int) -> None:
        """The timesteps of ``steps`` DDIM steps (diffusers' three spacings)."""
        n, c = self.num_train_timesteps, self.config
        if steps > n:
            raise ConfigError(f"steps: {steps} > the scheduler's {n} training timesteps")
        spacing = c.get("timestep_spacing", "leading")
        if spacing == "linspace":
            t = np.linspace(0, n - 1, steps).round()[::-1].copy().astype(np.int64)
        elif spacing == "leading":
            t = (np.arange(0, steps) * (n // steps)).round()[::-1].copy().astype(np.int64) + int(c.get("steps_offset", 0))
        elif spacing == "trailing":
            t = np.round(np.arange(n, 0, -n / steps)).astype(np.int64) - 1
        else:
            raise CheckpointError(f"scheduler: timestep_spacing {spacing!r} is not supported")
        self.num_inference_steps = steps
        self.timesteps = t

    def step(self, model_output: np.ndarray, timestep: int, sample: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One DDIM step with eta 0: ``(prev_sample, pred_original_sample)``, float32."""
        assert self.num_inference_steps is not None, "set_timesteps first"
        prev_t = int(timestep) - self.num_train_timesteps // self.num_inference_steps
        a_t = self.alphas_cumprod[int(timestep)]
        a_prev = self.alphas_cumprod[prev_t] if prev_t >= 0 else self.final_alpha_cumprod
        b_t = _F32(1) - a_t
        out = np.asarray(model_output, _F32)
        x = np.asarray(sample, _F32)
        kind = self.config.get("prediction_type", "epsilon")
        if kind == "epsilon":
            x0, eps = (x - np.sqrt(b_t) * out) / np.sqrt(a_t), out
        elif kind == "sample":
            x0 = out
            eps = (x - np.sqrt(a_t) * x0) / np.sqrt(b_t)
        elif kind == "v_prediction":
            x0 = np.sqrt(a_t) * x - np.sqrt(b_t) * out
            eps = np.sqrt(a_t) * out + np.sqrt(b_t) * x
        else:
            raise CheckpointError(f"scheduler: prediction_type {kind!r} is not supported")
        if self.config.get("clip_sample", True):
            r = _F32(self.config.get("clip_sample_range", 1.0))
            x0 = np.clip(x0, -r, r)
        prev = np.sqrt(a_prev) * x0 + np.sqrt(_F32(1) - a_prev - _F32(0)) * eps
        return prev.astype(_F32), x0.astype(_F32)


def ensemble_mean_std(bev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean (float32 sum / K, as torch's ``mean``) and population std (float64, as torch's Welford)
    over axis 1 of ``bev [B,K,H,W]``; std zeros for K = 1."""
    k = bev.shape[1]
    mean = np.add.reduce(bev.astype(_F32), axis=1) / _F32(k)
    if k == 1:
        return mean, np.zeros_like(mean)
    x = bev.astype(_F64)
    std = np.sqrt(((x - x.mean(axis=1, keepdims=True)) ** 2).mean(axis=1)).astype(_F32)
    return mean, std
