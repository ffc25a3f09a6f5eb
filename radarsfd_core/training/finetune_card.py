"""The model card (``README.md``) of a model ``radarsfd finetune`` made, from its ``finetune.json`` report.

A user deciding whether to deploy a tuned model needs, on one page: what it was tuned on, how long,
and its held-out figures before and after against the radar input and CFAR, with the commands that
check and deploy it. Everything on the card comes from the report; nothing is typed by hand.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["write_finetune_card"]

_ROWS = (("after", "tuned model (this directory)"), ("before", "un-tuned model"), ("radar_input", "radar input"),
         ("cfar", "CA-CFAR"))


def _table(methods: dict[str, dict[str, float]]) -> list[str]:
    lines = ["| method | CD mean | CD median | MHD mean | MHD median |", "|---|---|---|---|---|"]
    for key, label in _ROWS:
        if key in methods:
            m = methods[key]
            lines.append(f"| {label} | {m['cd_mean']:.3f} | {m['cd_median']:.3f} | {m['mhd_mean']:.3f} | "
                         f"{m['mhd_median']:.3f} |")
    return lines


def _bag_name(bag: Any) -> str:
    """A manifest's bag entry (a dict with its name, or a plain path) as the card shows it."""
    return str(bag.get("name", bag.get("path"))) if isinstance(bag, dict) else Path(str(bag)).name


def write_finetune_card(model_dir: str | Path, report: dict[str, Any]) -> Path:
    """Write ``MODEL_DIR/README.md`` from ``report`` (the dict :func:`~.finetune.finetune` returns)."""
    model_dir = Path(model_dir)
    pairs, training, heldout, cal = report["pairs"], report["training"], report["heldout"], report["calibration"]
    counts = pairs.get("counts") or {}
    methods = heldout["methods"]
    better = all(methods["after"][k] < methods[o][k] for o in ("before", "radar_input") for k in ("cd_mean", "mhd_mean"))
    ramp = cal.get("point_threshold_far")
    threshold = f"{cal['point_threshold']}" + ("" if ramp is None else f" at 0 m rising to {ramp} at 10.8 m")
    recording = pairs.get("recording_s")
    lines = [
        f"# Model card: `{report['model']}` (fine-tuned from `{report['base_model']}`)",
        "",
        f"`{report['base_model']}`'s U-Net fine-tuned on a user's own recording with `radarsfd finetune`; its "
        "frozen autoencoder, radar encoder and decoder are the base model's. One step, K = 1, "
        f"point threshold {threshold}, both fitted on the recording's held-out part.",
        "",
        "## Data",
        "",
        f"- Bags: {', '.join(_bag_name(b) for b in pairs.get('bags') or [])}",
        f"- Radar config: `{pairs.get('radar_config')}` (run the node with this config)",
        f"- Recording: {recording:.0f} s" if isinstance(recording, (int, float)) else "- Recording: unknown length",
        f"- Pairs: {counts.get('train', '?')} training, {counts.get('heldout', '?')} held out (whole stretches in "
        f"time); {pairs.get('train_pairs_used')} training inputs (evenly spaced pairs and, as the recipe asks, "
        "their mirrors)"
        + (f", plus a {report['radarhd_share']:.0%} share of RadarHD training pairs" if report["radarhd_share"] else ""),
        f"- Training: {training['steps']} steps in {training['seconds'] / 60:.1f} min (budget "
        f"{report['budget_minutes']} min) on {training['device']}, {training['threads']} threads; kept at step "
        f"{training['best_step']} by held-out CD + MHD; whole command {report['total_seconds'] / 60:.1f} min",
        "",
        f"## Held-out part ({heldout['frames']} frames, 1 in {heldout['every']}; RadarHD protocol, metres)",
        "",
        *_table(methods),
        "",
        ("The tuned model is below both the radar input and the un-tuned model on CD and MHD means here."
         if better else
         "**The tuned model does not beat both the radar input and the un-tuned model on CD and MHD means "
         "here**: record longer or more varied stretches (docs/adapt.md) before deploying it."),
        "",
        "The held-out part chose the kept step and the threshold, so these figures flatter the model a little; "
        "a second recording scored with `radarsfd evaluate --pairs` is the independent check.",
        "",
        "## Use",
        "",
        "```bash",
        f"ros2 run radarsfd_ros densify_node --ros-args -p model_dir:={model_dir.name} -p radar_config:=YOUR_CONFIG",
        f"radarsfd bag-replay OTHER_BAG --model {model_dir.name} --out out/replay",
        f"radarsfd evaluate --pairs OTHER_PAIRS/heldout --model {model_dir.name} --out out/eval",
        "```",
        "",
        "Everything above comes from `finetune.json` in this directory.",
        "",
    ]
    path = model_dir / "README.md"
    path.write_text("\n".join(lines))
    return path
