"""Pixel losses: SSIM, Dice, weighted L1, LPIPS refused without weights and computed with them."""

from __future__ import annotations

import pytest
import torch
from safetensors.torch import save_file

from radarsfd_core.errors import CheckpointError, ConfigError
from radarsfd_core.model.losses import LPIPS, PixelLoss, PixelLossConfig, dice_loss, ssim


def test_ssim_identity_and_degradation():
    g = torch.Generator().manual_seed(0)
    x = torch.rand(2, 1, 64, 64, generator=g)
    assert float(ssim(x, x)) == pytest.approx(1.0, abs=1e-5)
    noisy = (x + 0.2 * torch.randn(x.shape, generator=g)).clamp(0, 1)
    assert float(ssim(x, noisy)) < 0.9
    assert float(ssim(x, 1 - x)) < float(ssim(x, noisy))


def test_dice_and_weighted_l1():
    t = torch.zeros(1, 1, 8, 8)
    t[..., 2, 3] = 1
    assert float(dice_loss(t, t)) == pytest.approx(0.0, abs=1e-6)
    assert float(dice_loss(torch.zeros_like(t), t)) > 0.4
    plain = PixelLoss(PixelLossConfig(l1=1.0))
    weighted = PixelLoss(PixelLossConfig(l1=1.0, pos_weight=10.0))
    miss = torch.zeros_like(t)  # misses the one positive pixel
    assert float(weighted(miss, t)[0]) > float(plain(miss, t)[0])


def test_lpips_without_weights_is_refused():
    with pytest.raises(ConfigError, match="lpips > 0 needs local weights"):
        PixelLoss(PixelLossConfig(lpips=0.1))
    with pytest.raises(ConfigError, match="unknown keys"):
        PixelLossConfig.from_dict({"lpip": 1.0})


def _fake_lpips_files(tmp_path):
    torch.manual_seed(0)
    ref = LPIPS.__new__(LPIPS)
    torch.nn.Module.__init__(ref)
    vgg, c_in, idx = {}, 3, 0
    for v in LPIPS._VGG_CFG:
        if v == "M":
            idx += 1
            continue
        vgg[f"features.{idx}.weight"] = torch.randn(v, c_in, 3, 3) * 0.05
        vgg[f"features.{idx}.bias"] = torch.zeros(v)
        c_in, idx = v, idx + 2
    lin = {f"lin{i}.model.1.weight": torch.rand(1, c, 1, 1) for i, c in enumerate((64, 128, 256, 512, 512))}
    save_file(vgg, str(tmp_path / "vgg16.safetensors"))
    save_file(lin, str(tmp_path / "lin.safetensors"))
    return tmp_path / "vgg16.safetensors", tmp_path / "lin.safetensors"


def test_lpips_with_local_weights(tmp_path):
    vgg, lin = _fake_lpips_files(tmp_path)
    loss = PixelLoss(PixelLossConfig(l1=0.0, lpips=1.0, lpips_vgg_weights=str(vgg), lpips_lin_weights=str(lin)))
    x = torch.rand(1, 1, 32, 32)
    assert float(loss(x, x)[0]) == pytest.approx(0.0, abs=1e-6)
    y = torch.rand(1, 1, 32, 32, requires_grad=True)
    total, terms = loss(y, x)
    assert terms["lpips"] > 0
    total.backward()
    assert y.grad is not None and y.grad.abs().sum() > 0
    with pytest.raises(CheckpointError, match="does not exist"):
        LPIPS(tmp_path / "missing.safetensors", lin)
    with pytest.raises(CheckpointError, match="do not match LPIPS-VGG16"):
        LPIPS(lin, lin)
