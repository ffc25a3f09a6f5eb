"""Latent cache: contents equal direct encoding, keyed by the autoencoder, resumable."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from radarsfd_core.errors import ConfigError
from radarsfd_core.model.models import build_autoencoder
from radarsfd_core.model.models.conditioning import encode_latent, radar_latent
from radarsfd_core.training.data import make_sources
from radarsfd_core.training.latent_cache import CacheInterrupted, build_latent_cache


@pytest.fixture()
def source(tmp_path):
    rng = np.random.default_rng(0)
    (tmp_path / "pairs").mkdir()
    for i in range(2):
        np.savez(tmp_path / "pairs" / f"s{i}.npz", radar=rng.integers(0, 256, (5, 256, 64), dtype=np.uint8),
                 lidar=np.where(rng.random((5, 256, 512)) > 0.99, 255, 0).astype(np.uint8))
    train, _ = make_sources(dict(source="npz", npz_dir=str(tmp_path / "pairs"), val_fraction=0.5, split_seed=0,
                                 every=1, val_every=1, max_val_frames=None, max_train_pairs=None))
    return train


def test_cache_matches_direct_encoding_and_is_keyed(tmp_path, source):
    torch.manual_seed(0)
    vae = build_autoencoder("tiny").eval()
    c = build_latent_cache(vae, source, tmp_path / "c", "resize_bev", "binary", batch_size=2, autocast_dtype=None,
                           progress=False)
    assert c["lidar_z"].shape == (len(source), 4, 32, 64) and c["lidar_z"].dtype == np.float16
    radar, lidar = source.load(3)
    with torch.no_grad():
        lz = encode_latent(vae, torch.from_numpy((lidar > 0).astype(np.float32))[None, None])
        rz = radar_latent(vae, torch.from_numpy(radar.astype(np.float32) / 255)[None, None], "resize_bev")
    np.testing.assert_allclose(c["lidar_z"][3], lz[0].numpy(), atol=2e-2, rtol=1e-2)
    np.testing.assert_allclose(c["radar_z"][3], rz[0].numpy(), atol=2e-2, rtol=1e-2)
    other = build_latent_cache(build_autoencoder("tiny"), source, tmp_path / "c", "resize_bev", "binary",
                               autocast_dtype=None, progress=False)
    assert other["dir"] != c["dir"]
    again = build_latent_cache(vae, source, tmp_path / "c", "resize_latent", "binary", autocast_dtype=None, progress=False)
    assert again["dir"] != c["dir"]


def test_interrupted_build_resumes(tmp_path, source):
    vae = build_autoencoder("tiny").eval()
    calls = iter([False, True])
    with pytest.raises(CacheInterrupted, match="rerun to resume"):
        build_latent_cache(vae, source, tmp_path / "c", "resize_latent", batch_size=2, autocast_dtype=None,
                           progress=False, should_stop=lambda: next(calls, True))
    meta_file = next((tmp_path / "c").glob("*/meta.json"))
    assert 0 < json.loads(meta_file.read_text())["n_done"] < len(source)
    full = build_latent_cache(vae, source, tmp_path / "c", "resize_latent", batch_size=2, autocast_dtype=None,
                              progress=False)
    assert json.loads(meta_file.read_text())["n_done"] == len(source)
    # same batch size as the resumed build: the bitwise check is about resuming, and a batch of another
    # size may run other oneDNN kernels (1 float16 ulp apart on an AVX2-only AMD EPYC)
    fresh = build_latent_cache(vae, source, tmp_path / "fresh", "resize_latent", batch_size=2, autocast_dtype=None,
                               progress=False)
    np.testing.assert_array_equal(np.asarray(full["lidar_z"]), np.asarray(fresh["lidar_z"]))


def test_pairs_a_complete_sibling_cache_holds_are_copied_not_encoded(tmp_path, source):
    """Every-frame after every-4th: the overlap is copied, bitwise what encoding it would give."""
    torch.manual_seed(0)
    vae = build_autoencoder("tiny").eval()
    encoded: list[int] = []
    vae.encoder.register_forward_hook(lambda module, args, output: encoded.append(args[0].shape[0]))
    build = dict(alignment="resize_latent", lidar_target="binary", batch_size=1, autocast_dtype=None, progress=False)
    subset = source.subset([0, 2, 4])
    sibling = build_latent_cache(vae, subset, tmp_path / "c", **build)
    encoded.clear()
    full = build_latent_cache(vae, source, tmp_path / "c", **build)
    assert sum(encoded) == 2 * (len(source) - len(subset))  # radar and lidar of the other pairs only
    meta = json.loads((full["dir"] / "meta.json").read_text())
    assert meta["reused_from"] == {sibling["dir"].name: len(subset)} and meta["n_done"] == len(source)
    fresh = build_latent_cache(vae, source, tmp_path / "fresh", **build)
    for key in ("radar_z", "lidar_z"):
        np.testing.assert_array_equal(np.asarray(full[key]), np.asarray(fresh[key]))


def test_a_sibling_encoded_under_another_autocast_or_unfinished_is_not_reused(tmp_path, source):
    vae = build_autoencoder("tiny").eval()
    build = dict(alignment="resize_latent", lidar_target="binary", batch_size=1, autocast_dtype=None, progress=False)
    sibling = build_latent_cache(vae, source.subset([0, 1]), tmp_path / "c", **build)
    meta_path = sibling["dir"] / "meta.json"
    meta = json.loads(meta_path.read_text())
    assert meta["autocast"] == "none" and meta["kind"] == source.kind
    meta_path.write_text(json.dumps(dict(meta, autocast="bfloat16")))
    full = build_latent_cache(vae, source.subset([0, 1, 2]), tmp_path / "c", **build)
    assert json.loads((full["dir"] / "meta.json").read_text())["reused_from"] == {}
    unfinished = build_latent_cache(vae, source.subset([0, 1]), tmp_path / "d", **build)
    (unfinished["dir"] / "meta.json").write_text(json.dumps(dict(meta, n_done=1)))
    again = build_latent_cache(vae, source.subset([0, 1, 3]), tmp_path / "d", **build)
    assert json.loads((again["dir"] / "meta.json").read_text())["reused_from"] == {}


@pytest.mark.parametrize("alignment", ["resize_latent", "resize_bev"])
def test_onnxruntime_builds_the_cache_torch_would(tmp_path, source, alignment):
    """``encoder="onnxruntime"``: the same latents as torch's build to float16 storage, recorded as such."""
    torch.manual_seed(0)
    vae = build_autoencoder("tiny").eval()
    build = dict(alignment=alignment, lidar_target="binary", batch_size=2, autocast_dtype=None, progress=False)
    by_torch = build_latent_cache(vae, source, tmp_path / "torch", **build)
    by_ort = build_latent_cache(vae, source, tmp_path / "ort", encoder="onnxruntime", threads=1, **build)
    for key in ("radar_z", "lidar_z"):
        a, b = np.asarray(by_torch[key], np.float32), np.asarray(by_ort[key], np.float32)
        assert np.abs(a).max() > 0.1  # not an empty comparison
        np.testing.assert_allclose(b, a, atol=1e-4, rtol=1.5e-3)  # one float16 step apart at most
    assert json.loads((by_ort["dir"] / "meta.json").read_text())["encoder"] == "onnxruntime"
    assert json.loads((by_torch["dir"] / "meta.json").read_text())["encoder"] == "torch"


def test_the_encoder_is_kept_on_resume_and_not_mixed_across_siblings(tmp_path, source):
    vae = build_autoencoder("tiny").eval()
    build = dict(alignment="resize_latent", lidar_target="binary", batch_size=1, autocast_dtype=None, progress=False)
    calls = iter([False, True])
    with pytest.raises(CacheInterrupted):
        build_latent_cache(vae, source, tmp_path / "c", encoder="onnxruntime", should_stop=lambda: next(calls, True),
                           **build)
    resumed = build_latent_cache(vae, source, tmp_path / "c", **build)  # asked for torch: goes on as it began
    meta = json.loads((resumed["dir"] / "meta.json").read_text())
    assert meta["encoder"] == "onnxruntime" and meta["n_done"] == len(source)
    fresh = build_latent_cache(vae, source, tmp_path / "fresh", encoder="onnxruntime", **build)
    np.testing.assert_array_equal(np.asarray(resumed["lidar_z"]), np.asarray(fresh["lidar_z"]))

    sibling = build_latent_cache(vae, source.subset([0, 1]), tmp_path / "s", encoder="onnxruntime", **build)
    assert sibling["dir"].parent == tmp_path / "s"
    by_torch = build_latent_cache(vae, source.subset([0, 1, 2]), tmp_path / "s", **build)
    assert json.loads((by_torch["dir"] / "meta.json").read_text())["reused_from"] == {}


def test_cache_encoder_settings_are_checked(tmp_path, source):
    vae = build_autoencoder("tiny").eval()
    with pytest.raises(ConfigError, match="latent_cache.encoder"):
        build_latent_cache(vae, source, tmp_path / "c", "resize_latent", encoder="tensorrt", progress=False)
    with pytest.raises(ConfigError, match="float32"):
        build_latent_cache(vae, source, tmp_path / "c", "resize_latent", encoder="onnxruntime",
                           autocast_dtype=torch.bfloat16, progress=False)
