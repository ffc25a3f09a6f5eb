"""Autoencoder / U-Net presets, Marigold conv_in widening, conditioning and alignment shapes."""

from __future__ import annotations

import pytest
import torch

from radarsfd_core.errors import CheckpointError, ConfigError
from radarsfd_core.model.models import build_autoencoder, build_unet, load_autoencoder, widen_conv_in
from radarsfd_core.model.models.autoencoder import autoencoder_fingerprint
from radarsfd_core.model.models.conditioning import decode_latent, encode_latent, radar_latent
from radarsfd_core.model.models.unet import UNET_PRESETS, unet_uses_cross_attention


def test_widen_conv_in_preserves_response_on_duplicated_inputs():
    torch.manual_seed(0)
    unet = build_unet("tiny", conditioning="cross_attn")  # 4 input channels
    assert unet.config.in_channels == 4
    x = torch.randn(2, 4, 32, 64)
    t = torch.tensor([10, 900])
    ctx = torch.randn(2, 3, unet.config.cross_attention_dim)
    with torch.no_grad():
        ref = unet(x, t, encoder_hidden_states=ctx).sample
        widen_conv_in(unet, 8)
        assert unet.config.in_channels == 8 and unet.conv_in.in_channels == 8
        out = unet(torch.cat([x, x], dim=1), t, encoder_hidden_states=ctx).sample
    torch.testing.assert_close(out, ref, rtol=1e-4, atol=1e-5)


def test_widen_conv_in_rejects_non_multiple():
    unet = build_unet("tiny", conditioning="cross_attn")
    with pytest.raises(ConfigError, match="not a multiple"):
        widen_conv_in(unet, 6)


def test_cpu_small_preset_size_and_channels():
    unet = build_unet("cpu_small", conditioning="concat")
    n = sum(p.numel() for p in unet.parameters())
    assert 3e6 <= n <= 8e6, n
    assert unet.config.in_channels == 8 and not unet_uses_cross_attention(unet)
    ca = build_unet("tiny", conditioning="cross_attn")
    assert ca.config.in_channels == 4 and unet_uses_cross_attention(ca)


def test_random_init_is_seeded():
    a, b = build_unet("tiny", seed=3), build_unet("tiny", seed=3)
    for pa, pb in zip(a.parameters(), b.parameters()):
        assert torch.equal(pa, pb)


def test_unet_errors(tmp_path):
    with pytest.raises(ConfigError, match="unet preset: expected one of"):
        build_unet("huge")
    with pytest.raises(ConfigError, match="pretrained_path: required"):
        build_unet("tiny", init="pretrained")
    with pytest.raises(CheckpointError, match="does not exist"):
        build_unet("tiny", init="pretrained", pretrained_path=tmp_path / "missing")
    assert build_unet("tiny", init="auto", pretrained_path=tmp_path / "missing").config.in_channels == 8


def test_pretrained_4_channel_unet_is_widened_on_load(tmp_path):
    src = build_unet("tiny", conditioning="cross_attn", seed=1)
    src.save_pretrained(tmp_path / "unet")
    loaded = build_unet("tiny", conditioning="concat", init="pretrained", pretrained_path=tmp_path / "unet")
    assert loaded.config.in_channels == 8
    torch.testing.assert_close(loaded.conv_in.weight[:, :4] * 2, src.conv_in.weight)


def test_autoencoder_presets_and_scaling():
    vae = build_autoencoder("tiny")
    assert vae.config.scaling_factor == 1.0 and vae.config.in_channels == 1
    with pytest.raises(ConfigError, match="equal channels per level"):
        build_autoencoder("tiny", encoder_block_out_channels=(8, 16, 16, 16))
    with pytest.raises(ConfigError, match="autoencoder preset"):
        build_autoencoder("nope")


@pytest.mark.parametrize("alignment", ["resize_bev", "resize_latent"])
def test_latent_shapes(alignment):
    vae = build_autoencoder("tiny").eval()
    with torch.no_grad():
        z = encode_latent(vae, torch.rand(2, 1, 256, 512))
        assert z.shape == (2, 4, 32, 64)
        assert decode_latent(vae, z).shape == (2, 1, 256, 512)
        assert radar_latent(vae, torch.rand(2, 1, 256, 64), alignment).shape == (2, 4, 32, 64)
    with pytest.raises(ConfigError, match="alignment"):
        radar_latent(vae, torch.rand(1, 1, 256, 64), "stretch")


def test_three_channel_taesd_takes_1_channel_bevs():
    vae = build_autoencoder("taesd", encoder_block_out_channels=(8,) * 4, decoder_block_out_channels=(8,) * 4).eval()
    with torch.no_grad():
        z = encode_latent(vae, torch.rand(1, 1, 64, 64))
        assert z.shape == (1, 4, 8, 8) and decode_latent(vae, z).shape == (1, 1, 64, 64)


def test_autoencoder_save_load_and_fingerprint(tmp_path):
    vae = build_autoencoder("tiny")
    vae.save_pretrained(tmp_path / "vae")
    loaded = load_autoencoder(tmp_path / "vae")
    assert not any(p.requires_grad for p in loaded.parameters())
    assert autoencoder_fingerprint(loaded) == autoencoder_fingerprint(vae)
    with torch.no_grad():
        next(iter(loaded.parameters())).add_(1.0)
    assert autoencoder_fingerprint(loaded) != autoencoder_fingerprint(vae)
    with pytest.raises(CheckpointError, match="has no config.json"):
        load_autoencoder(tmp_path)


def test_presets_have_no_in_channels():
    assert all("in_channels" not in p for p in UNET_PRESETS.values())
