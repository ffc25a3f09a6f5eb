"""ONNX graphs of a pipeline directory: export, manifest, and the checks that make a stale graph an error.

``radarsfd export MODEL_DIR`` (:func:`export_graphs`) writes into the model directory::

    single_step.onnx     radar [B,1,256,64] float 0..1, noise [B,K,4,32,64]  ->  bev, spread [B,256,512]
                         encode -> align -> repeat K -> U-Net at t = T -> x0 -> decode -> clamp -> mean / std
    encode.onnx          radar [B,1,256,64]                                  ->  radar_z [B,4,32,64]
    unet_step.onnx       radar_z, sample [N,4,32,64], timestep int64 [N]     ->  model_output [N,4,32,64]
    decode.onnx          latent [N,4,32,64]                                  ->  bev [N,1,256,512] in [0, 1]
    onnx_manifest.json   sha256 of every graph and of the weights / configs they were exported from

A directory with a ``decoder/`` component (a cheaper decoder of the vae's latent) decodes with it in
``single_step`` and ``decode``; one with a ``radar_encoder/`` component (a cheaper radar encoder
into the vae's latent) encodes the radar with it in ``single_step`` and ``encode``. Their weights
and configs are then among the recorded sources, so adding, changing or removing either after
export makes the graphs stale.

The single-step graph is the default path (1 step, any K: the seeded x_T is an input, zeros for
the deterministic mode). Multi-step sampling runs ``unet_step.onnx`` once per step with the DDIM
arithmetic in Python, between ``encode.onnx`` and ``decode.onnx``.

The graphs hold no copy of the weights: every initializer is ONNX *external data* pointing at its
tensor inside the component's ``diffusion_pytorch_model.safetensors`` (safetensors stores raw
little-endian row-major tensors, exactly ONNX's layout), so the four graphs add well under 1 MB to
a model directory. This binds a graph to the exact weight bytes, which is why loading
(:func:`verify_graphs`) compares the sha256 recorded at export with the files on disk before any
graph is opened: a missing, corrupt or stale graph is a :class:`CheckpointError`, never a wrong BEV.
"""

from __future__ import annotations

import json
import os
import struct
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from radarsfd_core.errors import CheckpointError, ConfigError
from radarsfd_core.hashing import file_sha256

__all__ = [
    "GRAPH_FILES",
    "MANIFEST_FORMAT",
    "MANIFEST_NAME",
    "GraphManifest",
    "ensemble_mean_std",
    "export_graphs",
    "graph_sources",
    "verify_graphs",
]

MANIFEST_NAME = "onnx_manifest.json"
MANIFEST_FORMAT = "radarsfd-onnx-graphs/1"
#: graph name -> file in the model directory
GRAPH_FILES = {
    "single_step": "single_step.onnx",
    "encode": "encode.onnx",
    "unet_step": "unet_step.onnx",
    "decode": "decode.onnx",
}
#: files whose bytes the graphs depend on (weights the initializers point into, and the configs that
#: shaped the traced computation); their sha256 is recorded at export and checked at load
_WEIGHT_FILES = ("vae/diffusion_pytorch_model.safetensors", "unet/diffusion_pytorch_model.safetensors")
_CONFIG_FILES = ("vae/config.json", "unet/config.json", "scheduler/scheduler_config.json")
#: the optional components the graphs may hold (their files are recorded only when the directory has them)
_OPTIONAL_COMPONENTS = ("decoder", "radar_encoder")
#: pipeline_config.json fields the graphs bake in (the point threshold, steps and K do not matter)
_PIPELINE_FIELDS = ("conditioning", "alignment", "prediction_type")
OPSET = 17


def graph_sources(model_dir: str | Path) -> dict[str, str]:
    """sha256 of each file the graphs were built from, relative path -> hex (CheckpointError if one is missing)."""
    model_dir = Path(model_dir)
    out = {}
    optional = tuple(f"{comp}/{name}" for comp in _present_components(model_dir)
                     for name in ("diffusion_pytorch_model.safetensors", "config.json"))
    for rel in _WEIGHT_FILES + _CONFIG_FILES + optional:
        path = model_dir / rel
        if not path.is_file():
            raise CheckpointError(f"onnx graphs: {model_dir} has no {rel}")
        out[rel] = file_sha256(path)
    return out


def _present_components(model_dir: Path) -> tuple[str, ...]:
    """The optional components (``decoder``, ``radar_encoder``) a model directory has."""
    return tuple(comp for comp in _OPTIONAL_COMPONENTS if (model_dir / comp).exists())


@dataclass(frozen=True)
class GraphManifest:
    """A verified ``onnx_manifest.json``: where the graphs are and what they were exported with."""

    model_dir: Path
    graphs: dict[str, Path]
    single_step_timestep: int
    raw: dict[str, Any]


def _read_manifest(model_dir: Path) -> dict[str, Any]:
    path = model_dir / MANIFEST_NAME
    if not path.is_file():
        raise CheckpointError(
            f"onnx graphs: {model_dir} has no {MANIFEST_NAME} (no exported graphs; run `radarsfd export {model_dir}`)"
        )
    try:
        raw = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise CheckpointError(f"onnx graphs: {path} is not valid JSON: {err}") from None
    if not isinstance(raw, dict) or raw.get("format") != MANIFEST_FORMAT:
        got = raw.get("format") if isinstance(raw, dict) else type(raw).__name__
        raise CheckpointError(f"onnx graphs: {path} format {got!r}, expected {MANIFEST_FORMAT!r}")
    for key in ("graphs", "sources", "pipeline", "single_step_timestep"):
        if key not in raw:
            raise CheckpointError(f"onnx graphs: {path} lacks {key!r}")
    return raw


def verify_graphs(model_dir: str | Path, pipeline_config: Any | None = None) -> GraphManifest:
    """Check the manifest against the files on disk; CheckpointError names the first defect.

    Missing manifest or graph -> "no exported graphs" / "missing"; a graph whose bytes differ from
    its recorded sha256 -> "corrupt"; weights or configs that changed since export -> "stale".
    ``pipeline_config`` (a :class:`PipelineConfig`) is compared on the fields the graphs bake in.
    """
    model_dir = Path(model_dir)
    raw = _read_manifest(model_dir)
    graphs: dict[str, Path] = {}
    for name, file in GRAPH_FILES.items():
        entry = raw["graphs"].get(name)
        path = model_dir / file
        if entry is None or not path.is_file():
            raise CheckpointError(f"onnx graphs: {name} graph {path} is missing (re-run `radarsfd export {model_dir}`)")
        if file_sha256(path) != entry.get("sha256"):
            raise CheckpointError(
                f"onnx graphs: {path} is corrupt (sha256 differs from {MANIFEST_NAME}; re-run `radarsfd export {model_dir}`)"
            )
        graphs[name] = path
    recorded = raw["sources"]
    current = graph_sources(model_dir)
    for rel, digest in current.items():
        if rel not in recorded:
            raise CheckpointError(
                f"onnx graphs: stale, {rel} was added after the graphs were exported (they were built without it); "
                f"re-run `radarsfd export {model_dir}`"
            )
        if recorded.get(rel) != digest:
            raise CheckpointError(
                f"onnx graphs: stale, {rel} changed since the graphs were exported (sha256 "
                f"{str(recorded.get(rel))[:12]}... at export, {digest[:12]}... now); re-run `radarsfd export {model_dir}`"
            )
    for rel in sorted(set(recorded) - set(current)):
        raise CheckpointError(
            f"onnx graphs: stale, {rel} was removed after the graphs were exported (they were built with it); "
            f"re-run `radarsfd export {model_dir}`"
        )
    if pipeline_config is not None:
        for key in _PIPELINE_FIELDS:
            if raw["pipeline"].get(key) != getattr(pipeline_config, key):
                raise CheckpointError(
                    f"onnx graphs: stale, pipeline_config {key} is {getattr(pipeline_config, key)!r} but the graphs "
                    f"were exported for {raw['pipeline'].get(key)!r}; re-run `radarsfd export {model_dir}`"
                )
    return GraphManifest(model_dir, graphs, int(raw["single_step_timestep"]), raw)


# ---------------------------------------------------------------------------------------------- export
def _safetensors_index(path: Path) -> tuple[int, dict[str, Any]]:
    """(byte offset of the data section, header) of a safetensors file."""
    with open(path, "rb") as f:
        n = struct.unpack("<Q", f.read(8))[0]
        header = json.loads(f.read(n))
    return 8 + n, header


def _point_initializers_at_weights(model: Any, model_dir: Path) -> None:
    """Replace every initializer ``<component>.<key>`` by external data inside that component's safetensors."""
    from onnx import TensorProto

    comps = ("vae", "unet") + _present_components(model_dir)
    index = {comp: _safetensors_index(model_dir / comp / "diffusion_pytorch_model.safetensors") for comp in comps}
    for init in model.graph.initializer:
        comp, _, key = init.name.partition(".")
        if comp not in index or key not in index[comp][1]:
            raise CheckpointError(f"onnx export: initializer {init.name!r} is not a weight of {'/, '.join(comps)}/")
        base, header = index[comp]
        entry = header[key]
        if entry["dtype"] != "F32" or entry["shape"] != list(init.dims) or init.data_type != TensorProto.FLOAT:
            raise CheckpointError(
                f"onnx export: {comp}/{key} is {entry['dtype']} {entry['shape']} in safetensors but the graph needs "
                f"float32 {list(init.dims)} (graphs are exported from float32 weights)"
            )
        start, end = entry["data_offsets"]
        init.ClearField("raw_data")
        init.ClearField("float_data")
        del init.external_data[:]
        for k, v in (("location", f"{comp}/diffusion_pytorch_model.safetensors"), ("offset", str(base + start)),
                     ("length", str(end - start))):
            entry_proto = init.external_data.add()
            entry_proto.key, entry_proto.value = k, v
        init.data_location = TensorProto.EXTERNAL


def ensemble_mean_std(bev: Any) -> tuple[Any, Any]:
    """Mean and population std over the samples axis of ``bev [B,K,H,W]``, as two batched MatMuls
    with weights 1/K: ONNX Runtime's CPU ReduceMean over a middle axis took 6.7 ms on a 256 x 512
    BEV at K = 1 (one thread), the MatMul 0.6 ms, with identical results (docs/inference.md, Speed)."""
    import torch

    b, k, h, w = bev.shape
    flat = bev.reshape(b, k, h * w)
    weights = torch.ones_like(flat[:, :, :1]).transpose(1, 2) / k  # [B,1,K]
    mean = torch.matmul(weights, flat)  # [B,1,HW]
    centred = flat - mean
    var = torch.matmul(weights, centred * centred)
    return mean.reshape(b, h, w), var.sqrt().reshape(b, h, w)


def _graph_modules(pipe: Any) -> dict[str, tuple[Any, tuple, list[str], list[str], dict[str, dict[int, str]]]]:
    """The four traced modules with example inputs, names and dynamic axes.

    Each wrapper holds the pipeline's components under their directory names (``vae``, ``unet``,
    ``decoder``, ``radar_encoder``), so a traced initializer ``<component>.<key>`` names its
    safetensors tensor."""
    import torch

    from radarsfd_core.model.models.conditioning import decode_latent, denoise, radar_latent

    cfg = pipe.config
    hw = (32, 64)
    pipe.scheduler.set_timesteps(1)
    t_single = pipe.scheduler.timesteps[0]

    class Encode(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.vae, self.radar_encoder = pipe.vae, pipe.radar_encoder  # radar_encoder None: the vae's own

        def forward(self, radar):
            return radar_latent(self.vae, radar, cfg.alignment, hw, self.radar_encoder)

    class UNetStep(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.unet = pipe.unet

        def forward(self, radar_z, sample, timestep):
            return denoise(self.unet, sample, timestep, radar_z, None)

    class Decode(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.vae, self.decoder = pipe.vae, pipe.decoder  # decoder None: the vae's own

        def forward(self, latent):
            return decode_latent(self.vae, latent, self.decoder).clamp(0, 1)

    class SingleStep(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.vae, self.unet, self.decoder = pipe.vae, pipe.unet, pipe.decoder
            self.radar_encoder = pipe.radar_encoder

        def forward(self, radar, noise):  # noise [B,K,4,h,w]
            b, k = noise.shape[0], noise.shape[1]
            rz = radar_latent(self.vae, radar, cfg.alignment, hw, self.radar_encoder)  # [B,4,h,w]
            rz = rz[:, None].expand(-1, k, -1, -1, -1).reshape(-1, 4, *hw)  # = repeat_interleave(k, 0)
            x = noise.reshape(-1, 4, *hw)
            out = denoise(self.unet, x, t_single.reshape(1), rz, None)
            x0 = pipe.scheduler.step(out, t_single, x, eta=0.0).pred_original_sample
            bev = decode_latent(self.vae, x0, self.decoder).clamp(0, 1).reshape(b, k, 256, 512)
            return ensemble_mean_std(bev)

    radar = torch.rand(1, 1, 256, 64)
    z = torch.randn(2, 4, *hw)
    return {
        "single_step": (SingleStep(), (radar, torch.zeros(1, 1, 4, *hw)), ["radar", "noise"], ["bev", "spread"],
                        {"radar": {0: "batch"}, "noise": {0: "batch", 1: "samples"}, "bev": {0: "batch"}, "spread": {0: "batch"}}),
        "encode": (Encode(), (radar,), ["radar"], ["radar_z"], {"radar": {0: "batch"}, "radar_z": {0: "batch"}}),
        "unet_step": (UNetStep(), (z, z, torch.tensor([999, 999])), ["radar_z", "sample", "timestep"], ["model_output"],
                      {"radar_z": {0: "n"}, "sample": {0: "n"}, "timestep": {0: "n"}, "model_output": {0: "n"}}),
        "decode": (Decode(), (z,), ["latent"], ["bev"], {"latent": {0: "n"}, "bev": {0: "n"}}),
    }, int(t_single)


def onnx_gap_to_torch(path: Path, module: Any, example: tuple, input_names: list[str]) -> float:
    """Max |ORT - torch| of the saved graph on the example inputs (export self-test)."""
    import numpy as np
    import onnxruntime as ort
    import torch

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    got = sess.run(None, {n: t.numpy() for n, t in zip(input_names, example)})
    with torch.no_grad():
        ref = module(*example)
    ref = ref if isinstance(ref, tuple) else (ref,)
    return max(float(np.abs(g - r.numpy()).max()) for g, r in zip(got, ref))


def export_graphs(model_dir: str | Path, tolerance: float = 1e-4) -> Path:
    """Export the four graphs of ``model_dir`` and write the manifest; returns the manifest path.

    Each graph is traced from the float32 CPU pipeline, re-pointed at the safetensors weights,
    checked with ``onnx.checker`` and run once in ONNX Runtime against torch on batched inputs
    (max |diff| must stay below ``tolerance``) before anything in the directory is replaced.
    """
    try:
        import onnx
        import onnxruntime  # noqa: F401  (the self-test runs the graphs)
        import torch
    except ImportError as err:
        raise ConfigError(f"radarsfd export needs the onnx and onnxruntime packages: {err}") from None

    from radarsfd_core.model.pipelines.radarsfd_pipeline import RadarSFDPipeline

    model_dir = Path(model_dir)
    pipe = RadarSFDPipeline.from_pretrained(model_dir, device="cpu", dtype="float32", channels_last=False)
    if pipe.config.conditioning != "concat":
        raise ConfigError(f"radarsfd export: conditioning {pipe.config.conditioning!r} is not exportable (concat only)")
    sources = graph_sources(model_dir)
    modules, t_single = _graph_modules(pipe)
    entries: dict[str, dict[str, Any]] = {}
    staged: list[tuple[Path, Path]] = []
    try:
        with tempfile.TemporaryDirectory(prefix="radarsfd-export-") as tmp:
            for name, (module, example, ins, outs, axes) in modules.items():
                traced = Path(tmp) / f"{name}.onnx"  # weights embedded
                with torch.no_grad(), warnings.catch_warnings():
                    # shape-dependent Python branches are constant for the traced shapes; the
                    # self-test below runs other batch sizes and K
                    warnings.simplefilter("ignore", torch.jit.TracerWarning)
                    warnings.simplefilter("ignore", DeprecationWarning)
                    torch.onnx.export(module.eval(), example, str(traced), dynamo=False, input_names=ins,
                                      output_names=outs, dynamic_axes=axes, opset_version=OPSET,
                                      do_constant_folding=False)
                graph = onnx.load(str(traced))
                _point_initializers_at_weights(graph, model_dir)
                # external-data paths are relative to the graph file: stage it next to the weights
                final = model_dir / GRAPH_FILES[name]
                probe = model_dir / f".{GRAPH_FILES[name]}.new"
                staged.append((probe, final))
                onnx.save(graph, str(probe))
                onnx.checker.check_model(str(probe), full_check=True)
                diff = onnx_gap_to_torch(probe, module, _batched_example(name), ins)
                if not diff < tolerance:
                    raise CheckpointError(f"onnx export: {name} graph differs from torch by {diff:.3g} (> {tolerance:g})")
                entries[name] = {"file": final.name, "sha256": file_sha256(probe), "inputs": ins, "outputs": outs,
                                 "max_abs_diff_vs_torch": diff}
        for probe, final in staged:
            os.replace(probe, final)
    finally:
        for probe, _ in staged:
            probe.unlink(missing_ok=True)
    manifest = {
        "format": MANIFEST_FORMAT,
        "opset": OPSET,
        "precision": "float32",
        "exported_with": {"torch": torch.__version__, "onnx": onnx.__version__},
        "single_step_timestep": t_single,
        "pipeline": {k: getattr(pipe.config, k) for k in _PIPELINE_FIELDS},
        "decoder": "decoder" if pipe.decoder is not None else "vae",
        "radar_encoder": "radar_encoder" if pipe.radar_encoder is not None else "vae",
        "sources": sources,
        "graphs": entries,
    }
    path = model_dir / MANIFEST_NAME
    tmp_manifest = path.with_suffix(".json.new")
    tmp_manifest.write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    os.replace(tmp_manifest, path)
    return path


def _batched_example(name: str) -> tuple:
    """Inputs with batch 2 and K = 3, so the self-test exercises the dynamic axes."""
    import torch

    if name == "single_step":
        return torch.rand(2, 1, 256, 64), torch.randn(2, 3, 4, 32, 64)
    if name == "encode":
        return (torch.rand(2, 1, 256, 64),)
    if name == "unet_step":
        return torch.randn(3, 4, 32, 64), torch.randn(3, 4, 32, 64), torch.tensor([999, 666, 333])
    return (torch.randn(3, 4, 32, 64),)
