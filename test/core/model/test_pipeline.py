"""RadarSFDPipeline: shapes, dtypes, validation, determinism, save/load round trips, broken checkpoints."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch
from safetensors.torch import load_file, save_file

from radarsfd_core.errors import BevFormatError, CheckpointError, ConfigError
from radarsfd_core.model.pipelines import RadarSFDOutput, RadarSFDPipeline
from radarsfd_core.model.pipelines.testing import make_tiny_pipeline


@pytest.fixture(scope="module")
def pipe() -> RadarSFDPipeline:
    return make_tiny_pipeline(seed=0)


@pytest.fixture(scope="module")
def radar() -> np.ndarray:
    return np.random.default_rng(0).integers(0, 256, (256, 64), dtype=np.uint8)


def test_single_uint8_frame_shapes_and_range(pipe, radar):
    out = pipe(radar)
    assert isinstance(out, RadarSFDOutput)
    assert out.bev.shape == (256, 512) and out.bev.dtype == np.float32
    assert out.spread.shape == (256, 512) and out.spread.dtype == np.float32
    assert 0.0 <= out.bev.min() and out.bev.max() <= 1.0
    assert not out.spread.any()  # K = 1


def test_batch_float_input_multistep_ensemble(pipe, radar):
    batch = np.stack([radar, radar[::-1]]).astype(np.float32) / 255.0
    out = pipe(batch, steps=3, samples=2, seed=1)
    assert out.bev.shape == (2, 256, 512) and out.spread.shape == (2, 256, 512)
    assert out.spread.max() > 0  # gaussian x_T differ between the two samples
    assert np.all(out.spread >= 0) and out.spread.max() <= 0.5


def test_uint8_and_float_inputs_agree(pipe, radar):
    a = pipe(radar, seed=3).bev
    b = pipe(radar.astype(np.float32) / 255.0, seed=3).bev
    np.testing.assert_allclose(a, b, atol=1e-6)


def test_seeded_sampling_is_deterministic(pipe, radar):
    a = pipe(radar, steps=2, samples=3, seed=7)
    b = pipe(radar, steps=2, samples=3, seed=7)
    c = pipe(radar, steps=2, samples=3, seed=8)
    np.testing.assert_array_equal(a.bev, b.bev)
    np.testing.assert_array_equal(a.spread, b.spread)
    assert not np.array_equal(a.bev, c.bev)
    g1, g2 = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
    np.testing.assert_array_equal(pipe(radar, steps=2, generator=g1).bev, pipe(radar, steps=2, generator=g2).bev)


def test_zero_init_single_step_is_deterministic_without_seed(radar):
    p = make_tiny_pipeline(seed=0, init_noise="zero")
    a = p(radar, steps=1, samples=1, seed=None)
    b = p(radar, steps=1, samples=1, seed=None)
    np.testing.assert_array_equal(a.bev, b.bev)
    assert not a.spread.any()


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.zeros((256, 512), np.uint8), r"expected shape \(256, 64\)"),
        (np.zeros((2, 3, 256, 64), np.uint8), "expected shape"),
        (np.full((256, 64), np.nan, np.float32), "non-finite"),
        (np.full((256, 64), 2.0, np.float32), r"must lie in \[0, 1\]"),
        (np.zeros((256, 64), np.int32), "uint8 or float"),
        (np.zeros((0, 256, 64), np.uint8), "empty batch"),
    ],
)
def test_check_inputs_rejects(pipe, bad, match):
    with pytest.raises(BevFormatError, match=match):
        pipe(bad)


def test_points_and_uint8(pipe, radar):
    bev = np.zeros((256, 512), np.float32)
    bev[100, 256] = 0.9
    img = pipe.to_uint8(bev, threshold=0.5)
    assert img.dtype == np.uint8 and img.sum() == 255
    pts = pipe.points(bev, threshold=0.5)
    assert pts.shape == (1, 2) and pts.dtype == np.float32
    assert abs(pts[0, 0] - 100 * 10.8 / 255) < 0.05  # straight ahead, range row 100


@pytest.mark.parametrize("conditioning, alignment", [("concat", "resize_latent"), ("concat", "resize_bev"),
                                                     ("cross_attn", "resize_latent")])
def test_save_load_round_trip_identical(tmp_path, radar, conditioning, alignment):
    p = make_tiny_pipeline(seed=1, conditioning=conditioning, alignment=alignment, num_inference_steps=2)
    p.save_pretrained(tmp_path / "pipe")
    files = {f.name for f in (tmp_path / "pipe").rglob("*") if f.is_file()}
    assert "pipeline_config.json" in files and "diffusion_pytorch_model.safetensors" in files
    assert not any(f.endswith((".bin", ".pt", ".pth", ".pkl")) for f in files)
    q = RadarSFDPipeline.from_pretrained(tmp_path / "pipe")
    assert q.config == p.config
    np.testing.assert_array_equal(p(radar, samples=2, seed=4).bev, q(radar, samples=2, seed=4).bev)


def test_bf16_autocast_close_to_fp32(tmp_path, radar):
    p = make_tiny_pipeline(seed=0)
    p.save_pretrained(tmp_path / "p")
    q = RadarSFDPipeline.from_pretrained(tmp_path / "p", dtype="bfloat16")
    seen: dict[str, set] = {"fp32": set(), "bf16": set()}  # dtypes the U-Net's input conv produces
    hooks = [pipe.unet.conv_in.register_forward_hook(lambda m, i, out, key=key: seen[key].add(out.dtype))
             for pipe, key in ((p, "fp32"), (q, "bf16"))]
    try:
        diff = np.abs(p(radar).bev - q(radar).bev)
    finally:
        for hook in hooks:
            hook.remove()
    assert seen == {"fp32": {torch.float32}, "bf16": {torch.bfloat16}}  # the dtype really was applied
    assert 0.0 < diff.max() and diff.mean() < 0.05  # bf16 rounding shows, but stays small


def test_missing_dir_is_checkpoint_error(tmp_path):
    with pytest.raises(CheckpointError, match="no pipeline_config.json"):
        RadarSFDPipeline.from_pretrained(tmp_path / "nope")


def test_corrupt_weights_is_checkpoint_error(tmp_path):
    p = make_tiny_pipeline()
    p.save_pretrained(tmp_path / "p")
    (tmp_path / "p" / "unet" / "diffusion_pytorch_model.safetensors").write_bytes(b"not a safetensors file")
    with pytest.raises(CheckpointError, match="unet: cannot load UNet2DConditionModel"):
        RadarSFDPipeline.from_pretrained(tmp_path / "p")


def test_mismatched_weights_is_checkpoint_error(tmp_path):
    p = make_tiny_pipeline()
    p.save_pretrained(tmp_path / "p")
    f = tmp_path / "p" / "vae" / "diffusion_pytorch_model.safetensors"
    sd = load_file(str(f))
    key = next(k for k in sd if k.endswith("weight") and sd[k].ndim == 4)
    sd[key] = torch.zeros(3, 3, 3, 3)
    save_file(sd, str(f))
    with pytest.raises(CheckpointError, match="vae: cannot load AutoencoderTiny"):
        RadarSFDPipeline.from_pretrained(tmp_path / "p")


def test_missing_weight_keys_is_checkpoint_error(tmp_path):
    p = make_tiny_pipeline()
    p.save_pretrained(tmp_path / "p")
    f = tmp_path / "p" / "unet" / "diffusion_pytorch_model.safetensors"
    sd = load_file(str(f))
    del sd[sorted(sd)[5]]
    save_file(sd, str(f))
    with pytest.raises(CheckpointError, match=r"unet: weights in .* do not match config.json: 1 missing"):
        RadarSFDPipeline.from_pretrained(tmp_path / "p")


def test_pickle_only_dir_is_refused(tmp_path):
    p = make_tiny_pipeline()
    p.save_pretrained(tmp_path / "p")
    f = tmp_path / "p" / "unet" / "diffusion_pytorch_model.safetensors"
    f.rename(f.with_suffix(".bin"))
    with pytest.raises(CheckpointError, match="pickle .bin files are refused"):
        RadarSFDPipeline.from_pretrained(tmp_path / "p")


def test_config_mismatch_is_checkpoint_error(tmp_path):
    p = make_tiny_pipeline()
    p.save_pretrained(tmp_path / "p")
    cfg_file = tmp_path / "p" / "pipeline_config.json"
    cfg = json.loads(cfg_file.read_text())
    cfg["conditioning"] = "cross_attn"
    cfg_file.write_text(json.dumps(cfg))
    with pytest.raises(CheckpointError, match="cond_encoder: checkpoint directory .* does not exist"):
        RadarSFDPipeline.from_pretrained(tmp_path / "p")
    cfg["conditioning"] = "sideways"
    cfg_file.write_text(json.dumps(cfg))
    with pytest.raises(CheckpointError, match="conditioning: expected"):
        RadarSFDPipeline.from_pretrained(tmp_path / "p")
    cfg_file.write_text("{broken")
    with pytest.raises(CheckpointError, match="pipeline_config.json is invalid"):
        RadarSFDPipeline.from_pretrained(tmp_path / "p")


def test_unet_in_channels_must_match_conditioning():
    p = make_tiny_pipeline()
    with pytest.raises(ConfigError, match="cond_encoder: required"):
        RadarSFDPipeline(p.vae, p.unet, p.scheduler, dataclasses.replace(p.config, conditioning="cross_attn"))


def test_zero_init_single_sample_is_seed_free_but_ensembles_still_differ(radar):
    zero = make_tiny_pipeline(seed=0, init_noise="zero")
    a, b = zero(radar, seed=1), zero(radar, seed=2)
    np.testing.assert_array_equal(a.bev, b.bev)  # x_T = 0: the deterministic single-step mode
    ens = zero(radar, steps=2, samples=3, seed=1)
    assert ens.spread.max() > 0  # an ensemble draws x_T, else it would be K copies of one sample
    np.testing.assert_array_equal(ens.bev, zero(radar, steps=2, samples=3, seed=1).bev)


def test_pipeline_config_is_frozen_and_written_validated(tmp_path):
    from radarsfd_core.model.pipelines.radarsfd_pipeline import write_pipeline_config

    p = make_tiny_pipeline()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.config.point_threshold = 0.1
    changed = dataclasses.replace(p.config, point_threshold=0.125)
    assert p.config.point_threshold != 0.125  # the loaded model's config is untouched
    p.save_pretrained(tmp_path / "p")
    write_pipeline_config(tmp_path / "p", changed)
    assert RadarSFDPipeline.from_pretrained(tmp_path / "p").config.point_threshold == 0.125
    before = (tmp_path / "p" / "pipeline_config.json").read_text()
    with pytest.raises(ConfigError, match=r"point_threshold: expected in \[0, 1\)"):
        write_pipeline_config(tmp_path / "p", dataclasses.replace(p.config, point_threshold=1.5))
    assert (tmp_path / "p" / "pipeline_config.json").read_text() == before
