"""The cheaper decoder component: shapes and config round trip, the exact fold of the shipped
decoder's full-resolution stage, torch vs ONNX Runtime parity of a directory that carries it, and
the stale checks that cover it (changed, added, removed).

The shipped default model carries a decoder component and the same ``ae_cpu`` vae the decoder was
folded from; a directory without a decoder is a tiny pipeline exported here (none ships any more)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from radarsfd_core.defaults import DEFAULT_MODEL_NAME
from radarsfd_core.errors import CheckpointError, ConfigError
from radarsfd_core.model.backends import load_backend
from radarsfd_core.model.backends.graphs import MANIFEST_NAME, export_graphs, verify_graphs
from radarsfd_core.model.models._loading import load_diffusers_dir
from radarsfd_core.model.models.autoencoder import build_autoencoder, decode_bev
from radarsfd_core.model.models.pixel_shuffle_decoder import (
    DECODER_PRESETS, PixelShuffleDecoder, build_decoder,
)
from radarsfd_core.model.pipelines.radarsfd_pipeline import RadarSFDPipeline
from radarsfd_core.model.pipelines.testing import make_tiny_pipeline

REPO = Path(__file__).resolve().parents[3]
#: the one shipped model: it has a ``decoder/`` component beside its vae
SHIPPED = REPO / "models" / DEFAULT_MODEL_NAME
SHIPPED_VAE = SHIPPED / "vae"


def test_shapes_and_config_round_trip(tmp_path):
    torch.manual_seed(0)
    dec = build_decoder("tiny").eval()
    z = torch.randn(2, 4, 32, 64)
    with torch.no_grad():
        out = dec.decode(z).sample
    assert out.shape == (2, 1, 256, 512) and dec.upscale == 8
    dec.save_pretrained(str(tmp_path / "decoder"), safe_serialization=True)
    assert not list((tmp_path / "decoder").glob("*.bin"))
    loaded = load_diffusers_dir(PixelShuffleDecoder, tmp_path / "decoder", "decoder").eval()
    public = lambda cfg: {k: list(v) if isinstance(v, tuple) else v for k, v in cfg.items() if not k.startswith("_")}  # noqa: E731
    assert public(loaded.config) == public(dec.config)
    with torch.no_grad():
        assert torch.equal(loaded.decode(z).sample, out)


def test_bad_config_is_a_config_error():
    with pytest.raises(ConfigError, match="equal per level"):
        PixelShuffleDecoder(block_out_channels=(8, 16), num_blocks=(1, 1))
    with pytest.raises(ConfigError, match="preset"):
        build_decoder("nope")


@pytest.mark.parametrize("source", ["tiny", "shipped"])
def test_fold_reproduces_the_tiny_decoder_inside_the_outer_ring(source):
    """The folded head is the shipped stage's linear map: equal but for the outermost pixel ring."""
    if source == "shipped":
        from radarsfd_core.model.models.autoencoder import load_autoencoder

        vae, kwargs = load_autoencoder(SHIPPED_VAE), DECODER_PRESETS["shuffle2"]
    else:
        torch.manual_seed(1)
        vae, kwargs = build_autoencoder("tiny").eval(), DECODER_PRESETS["tiny"]
    dec = PixelShuffleDecoder.from_tiny_decoder(vae, **kwargs).eval()
    z = torch.randn(2, 4, 32, 64, generator=torch.Generator().manual_seed(0)) * 2
    with torch.no_grad():
        ref, got = decode_bev(vae, z), decode_bev(dec, z)  # both 0..1 (the decode convention)
    assert got.shape == ref.shape == (2, 1, 256, 512)
    assert ref.std() > 1e-3
    torch.testing.assert_close(got[..., 1:-1, 1:-1], ref[..., 1:-1, 1:-1], rtol=0, atol=2e-5)


def test_fold_refuses_a_decoder_it_cannot_fold():
    vae = build_autoencoder("tiny", num_decoder_blocks=(1, 1, 1, 1))  # a block at full resolution: not linear
    with pytest.raises(ConfigError, match="cannot fold"):
        PixelShuffleDecoder.from_tiny_decoder(vae, **DECODER_PRESETS["tiny"])
    with pytest.raises(ConfigError, match="exceeds"):
        PixelShuffleDecoder.from_tiny_decoder(build_autoencoder("tiny"), block_out_channels=(8, 8, 8), num_blocks=(2, 1, 1))


def test_a_decoder_that_does_not_fit_the_vae_is_refused():
    pipe = make_tiny_pipeline(seed=0)
    with pytest.raises(CheckpointError, match="does not fit"):
        RadarSFDPipeline(pipe.vae, pipe.unet, pipe.scheduler, pipe.config, decoder=build_decoder("tiny", shuffle_factor=4))


def _pipeline_with_decoder(seed: int) -> tuple[RadarSFDPipeline, RadarSFDPipeline]:
    """(tiny pipeline, the same with a decoder component that differs from its vae's decoder)."""
    pipe = make_tiny_pipeline(seed=seed)
    with torch.no_grad():
        pipe.vae.decoder.layers[-1].bias.fill_(0.5)  # a mid-range BEV, not one clamped to 0
        dec = PixelShuffleDecoder.from_tiny_decoder(pipe.vae, **DECODER_PRESETS["tiny"])
        dec.layers[-2].weight.mul_(1.5)  # a decoder of its own, so the graphs must use it to match
    return pipe, RadarSFDPipeline(pipe.vae, pipe.unet, pipe.scheduler, pipe.config, decoder=dec)


@pytest.fixture(scope="module")
def exported_with_decoder(tmp_path_factory) -> tuple[RadarSFDPipeline, Path]:
    """(the tiny pipeline without a decoder, in memory; the directory of the same with one, exported once)."""
    plain, with_dec = _pipeline_with_decoder(seed=3)
    path = with_dec.save_pretrained(tmp_path_factory.mktemp("fastdec") / "with_decoder")
    export_graphs(path)
    return plain, path


@pytest.fixture(scope="module")
def exported_without_decoder(exported_with_decoder, tmp_path_factory) -> Path:
    """The same tiny pipeline without a decoder component, saved and exported (decodes with its vae)."""
    plain, _ = exported_with_decoder
    path = plain.save_pretrained(tmp_path_factory.mktemp("plaindec") / "without_decoder")
    export_graphs(path)
    return path


def test_the_shipped_model_decodes_with_its_decoder_component():
    """The default model's decoder is the pixel-shuffle one, and its torch pipeline uses it."""
    backend = load_backend(SHIPPED, "torch", precision="float32")
    assert isinstance(backend.pipeline.decoder, PixelShuffleDecoder)
    z = torch.randn(1, 4, 32, 64, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        assert decode_bev(backend.pipeline.decoder, z).shape == (1, 1, 256, 512)


def test_export_parity_with_the_decoder(exported_with_decoder):
    plain, dec_dir = exported_with_decoder
    assert (dec_dir / "decoder" / "config.json").is_file()
    radar = np.random.default_rng(0).integers(0, 256, (2, 256, 64), dtype=np.uint8)
    torch_b = load_backend(dec_dir, "torch", precision="float32")
    ort_b = load_backend(dec_dir, "onnxruntime")
    assert torch_b.pipeline.decoder is not None
    for steps, samples in ((1, 1), (1, 3), (2, 2)):
        ref = torch_b(radar, steps=steps, samples=samples, seed=7)
        got = ort_b(radar, steps=steps, samples=samples, seed=7)
        assert ref.bev.std() > 1e-3 and 0 < ref.bev.min() and ref.bev.max() < 1  # not a clamped constant
        assert np.abs(ref.bev - got.bev).max() < 1e-4, (steps, samples)
        assert np.abs(ref.spread - got.spread).max() < 1e-4, (steps, samples)
        # the graphs decode with the decoder component, not with the vae's own decoder
        assert np.abs(plain(radar, steps=steps, samples=samples, seed=7).bev - got.bev).max() > 1e-2
    single = ort_b(radar[0], seed=7)
    assert single.bev.shape == (256, 512)


def _flip_a_decoder_weight_bit(model: Path) -> None:
    """One bit of the decoder's weights changed in place: the smallest edit the stale check must see."""
    weights = model / "decoder" / "diffusion_pytorch_model.safetensors"
    data = bytearray(weights.read_bytes())
    data[-3] ^= 0x01
    weights.write_bytes(bytes(data))


@pytest.mark.parametrize("change", ["decoder_weight", "decoder_removed"])
def test_stale_check_covers_the_shipped_decoder(tmp_path, change):
    """The shipped graphs were exported with its decoder: changing or removing it makes them stale."""
    model = Path(shutil.copytree(SHIPPED, tmp_path / "m"))
    verify_graphs(model)
    if change == "decoder_weight":
        _flip_a_decoder_weight_bit(model)
    else:
        shutil.rmtree(model / "decoder")
    with pytest.raises(CheckpointError, match="stale.*decoder/"):
        verify_graphs(model)


@pytest.mark.parametrize("change, message", [
    ("decoder_weight", "stale.*decoder/diffusion_pytorch_model.safetensors changed"),
    ("decoder_config", "stale.*decoder/config.json changed"),
    ("decoder_removed", "stale.*decoder/.*removed"),
    ("decoder_added", "stale.*decoder/.*added"),
])
def test_stale_check_covers_the_decoder(exported_with_decoder, exported_without_decoder, tmp_path, change, message):
    _, dec_dir = exported_with_decoder
    # "added": a directory exported without a decoder gains one
    model = Path(shutil.copytree(exported_without_decoder if change == "decoder_added" else dec_dir, tmp_path / "m"))
    verify_graphs(model)
    if change == "decoder_weight":
        _flip_a_decoder_weight_bit(model)
    elif change == "decoder_config":
        cfg = model / "decoder" / "config.json"
        cfg.write_text(cfg.read_text().replace('"act_fn": "relu"', '"act_fn": "silu"'))
    elif change == "decoder_removed":
        shutil.rmtree(model / "decoder")
    else:
        shutil.copytree(dec_dir / "decoder", model / "decoder")
    with pytest.raises(CheckpointError, match=message):
        verify_graphs(model)
    with pytest.raises(CheckpointError, match="stale"):
        load_backend(model, "onnxruntime")


def test_manifest_names_the_decoder(exported_with_decoder, exported_without_decoder):
    import json

    _, dec_dir = exported_with_decoder
    plain, dec, shipped = (json.loads((d / MANIFEST_NAME).read_text())
                           for d in (exported_without_decoder, dec_dir, SHIPPED))
    assert plain.get("decoder", "vae") == "vae" and not any(k.startswith("decoder/") for k in plain["sources"])
    for manifest in (dec, shipped):
        assert manifest["decoder"] == "decoder"
        assert len(manifest["sources"]["decoder/diffusion_pytorch_model.safetensors"]) == 64


def test_levels_init_copies_the_levels_it_keeps():
    """``init: levels`` (a head that cannot be folded): conv_in, blocks and the convs between levels
    start as the vae decoder's, the head is new."""
    torch.manual_seed(4)
    vae = build_autoencoder("tiny").eval()
    dec = PixelShuffleDecoder.from_tiny_levels(vae, block_out_channels=(8, 8), num_blocks=(1, 1), shuffle_factor=4)
    old, new = list(vae.decoder.layers), list(dec.layers)
    for i_new, i_old in ((0, 0), (2, 2), (4, 4), (5, 5)):  # conv_in, level-0 block, conv after upsample, level-1 block
        assert all(torch.equal(a, b) for a, b in zip(new[i_new].state_dict().values(), old[i_old].state_dict().values()))
    assert dec.decode(torch.randn(1, 4, 32, 64)).sample.shape == (1, 1, 256, 512)
    with pytest.raises(ConfigError, match="levels"):
        PixelShuffleDecoder.from_tiny_levels(vae, block_out_channels=(8,) * 4, num_blocks=(1,) * 4, shuffle_factor=1)
