"""The cheaper radar encoder: its start from the vae encoder, its contract, and a pipeline / graphs
that encode the radar with it (and only the radar)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import torch

from radarsfd_core.errors import CheckpointError, ConfigError
from radarsfd_core.model.backends import load_backend
from radarsfd_core.model.backends.graphs import export_graphs, verify_graphs
from radarsfd_core.model.models.autoencoder import build_autoencoder
from radarsfd_core.model.models.conditioning import encode_latent, radar_latent
from radarsfd_core.model.models.pixel_unshuffle_encoder import (
    ENCODER_PRESETS, PixelUnshuffleEncoder, build_radar_encoder, check_radar_encoder_fits,
)
from radarsfd_core.model.pipelines.radarsfd_pipeline import RadarSFDPipeline
from radarsfd_core.model.pipelines.testing import make_tiny_pipeline


def _tiny_student(vae, seed: int = 0) -> PixelUnshuffleEncoder:
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return PixelUnshuffleEncoder.from_tiny_encoder(vae, **ENCODER_PRESETS["tiny"]).eval()


def test_levels_start_as_the_vae_encoders_later_levels():
    vae = build_autoencoder("tiny")
    student = _tiny_student(vae)
    old, new = list(vae.encoder.layers), list(student.layers)
    # vae: conv_in, block | stride, block | stride, block | stride, block | conv_out
    # new: unshuffle, conv, act, conv | block | stride, block | stride, block | conv_out
    for o, n in ((old[3], new[4]), (old[4], new[5]), (old[5], new[6]), (old[6], new[7]), (old[7], new[8]),
                 (old[8], new[9])):
        for (ko, vo), (kn, vn) in zip(o.state_dict().items(), n.state_dict().items()):
            assert ko == kn and torch.equal(vo, vn)
    assert isinstance(new[0], torch.nn.PixelUnshuffle) and student.downscale == 8
    bev = torch.rand(2, 1, 256, 64)
    assert encode_latent(vae, bev, student).shape == encode_latent(vae, bev).shape == (2, 4, 32, 8)


def test_a_layout_that_does_not_fit_is_a_named_error():
    vae = build_autoencoder("tiny")
    with pytest.raises(ConfigError, match="does not fit the vae encoder's levels"):
        PixelUnshuffleEncoder.from_tiny_encoder(vae, block_out_channels=(8, 8), num_blocks=(1, 1), unshuffle_factor=4)
    with pytest.raises(ConfigError, match="does not fit"):  # more blocks than the vae has to copy
        PixelUnshuffleEncoder.from_tiny_encoder(vae, block_out_channels=(8, 8, 8), num_blocks=(2, 1, 1))
    with pytest.raises(ConfigError, match="equal per level"):
        PixelUnshuffleEncoder(block_out_channels=(8, 16, 16), num_blocks=(1, 1, 1))
    with pytest.raises(ConfigError, match="preset"):
        build_radar_encoder("huge")
    with pytest.raises(CheckpointError, match="does not fit the vae"):  # /4 instead of /8
        check_radar_encoder_fits(PixelUnshuffleEncoder(block_out_channels=(8, 8), num_blocks=(1, 1)), vae)


@pytest.fixture()
def pipe_with_encoder():
    pipe = make_tiny_pipeline(seed=3, prediction_type="sample", init_noise="zero")
    encoder = _tiny_student(pipe.vae, seed=4)
    return RadarSFDPipeline(pipe.vae, pipe.unet, pipe.scheduler, pipe.config, radar_encoder=encoder), pipe


def test_the_pipeline_encodes_the_radar_with_the_component(pipe_with_encoder, tmp_path):
    with_enc, without = pipe_with_encoder
    radar = np.random.default_rng(0).integers(0, 256, (2, 256, 64), dtype=np.uint8)
    x = torch.from_numpy(radar.astype(np.float32) / 255)[:, None]
    z, _, _, _ = with_enc.predict_latents(radar, steps=1, samples=1)
    z_vae, _, _, _ = without.predict_latents(radar, steps=1, samples=1)
    assert not torch.allclose(z, z_vae)  # the student, not the vae, encoded the radar
    # ... and through exactly the conditioning path training uses
    rz = radar_latent(with_enc.vae, x, "resize_latent", encoder=with_enc.radar_encoder)
    with_enc.scheduler.set_timesteps(1)
    t = with_enc.scheduler.timesteps[0]
    from radarsfd_core.model.models.conditioning import denoise

    out = denoise(with_enc.unet, torch.zeros(2, 4, 32, 64), t, rz, None)
    torch.testing.assert_close(z, with_enc.scheduler.step(out, t, torch.zeros_like(out)).pred_original_sample)
    # save / load round trip keeps the component
    loaded = RadarSFDPipeline.from_pretrained(with_enc.save_pretrained(tmp_path / "m"))
    assert loaded.radar_encoder is not None
    np.testing.assert_array_equal(loaded(radar).bev, with_enc(radar).bev)


def test_cross_attention_refuses_a_radar_encoder():
    pipe = make_tiny_pipeline(seed=1, conditioning="cross_attn")
    vae_pipe = make_tiny_pipeline(seed=1)
    with pytest.raises(ConfigError, match="only concat"):
        RadarSFDPipeline(pipe.vae, pipe.unet, pipe.scheduler, pipe.config, pipe.cond_encoder,
                         radar_encoder=_tiny_student(vae_pipe.vae))


def test_graphs_encode_with_the_component_and_go_stale_without_it(pipe_with_encoder, tmp_path):
    with_enc, _ = pipe_with_encoder
    model = with_enc.save_pretrained(tmp_path / "m")
    manifest = export_graphs(model)
    import json

    raw = json.loads(manifest.read_text())
    assert raw["radar_encoder"] == "radar_encoder" and "radar_encoder/config.json" in raw["sources"]
    radar = np.random.default_rng(1).integers(0, 256, (1, 256, 64), dtype=np.uint8)
    ref = load_backend(model, "torch", precision="float32")(radar)
    got = load_backend(model, "onnxruntime")(radar)
    assert np.abs(ref.bev - got.bev).max() < 1e-4
    shutil.rmtree(model / "radar_encoder")  # the graphs were built with it
    with pytest.raises(CheckpointError, match="radar_encoder/.*removed after the graphs were exported"):
        verify_graphs(model)
