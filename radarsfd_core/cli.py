"""The ``radarsfd`` command: one entry point, one module per subcommand, listed by group in ``--help``.

Each subcommand lives in ``radarsfd_core.commands.<name>`` and exposes
``add_arguments(parser)`` and ``run(args) -> int``. Modules are imported only when
their subcommand runs, so ``radarsfd evaluate`` does not pay for torch start-up.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path
from typing import Sequence

from radarsfd_core import __version__
from radarsfd_core.errors import RadarSFDError

#: subcommand -> (module, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("radarsfd_core.commands.demo", "the shipped model on the shipped real RadarHD sample, then a simulated raw-ADC run"),
    "evaluate": ("radarsfd_core.commands.evaluate", "score methods on RadarHD data with the RadarHD protocol"),
    "bag-replay": ("radarsfd_core.commands.bag_replay", "replay a recorded bag through the node's per-frame code, scored"),
    "export": ("radarsfd_core.commands.export", "write a model directory's ONNX graphs (the onnxruntime backend)"),
    "simulate": ("radarsfd_core.commands.simulate", "write a simulated radar + lidar ROS 2 bag"),
    "sim-pairs": ("radarsfd_core.commands.sim_pairs",
                  "write simulated radar BEV / lidar label pairs (domain-randomised) as pair files"),
    "pairs-from-bag": ("radarsfd_core.commands.pairs_from_bag",
                       "radar + lidar bags of your own recording -> training pairs, held-out part split by time"),
    "finetune": ("radarsfd_core.commands.finetune",
                 "adapt a model to your own pairs on a CPU: trained, calibrated, exported, with a model card"),
    "build-demo-sample": ("radarsfd_core.commands.build_demo_sample", "rebuild the shipped RadarHD sample from a RadarHD clone"),
    "train-autoencoder": ("radarsfd_core.commands.train_autoencoder", "train the BEV autoencoder"),
    "train": ("radarsfd_core.commands.train", "train the latent diffusion denoiser"),
    "train-decoder": ("radarsfd_core.commands.train_decoder",
                      "distil a cheaper decoder against a model's frozen latent"),
    "train-radar-encoder": ("radarsfd_core.commands.train_radar_encoder",
                            "distil a cheaper radar encoder against a model's frozen vae encoder"),
    "distill-unet": ("radarsfd_core.commands.distill_unet", "distil a smaller U-Net against a model's frozen U-Net"),
    "distill-targets": ("radarsfd_core.commands.distill_targets",
                        "write a teacher setting's masks for distilling it into the single step"),
    "interpolate-unet": ("radarsfd_core.commands.interpolate_unet",
                         "a model whose U-Net is interpolated between a base and a fine-tuned U-Net"),
    "calibrate-threshold": ("radarsfd_core.commands.calibrate_threshold",
                            "choose a model's point threshold on the validation split"),
    "calibrate-confidence": ("radarsfd_core.commands.calibrate_confidence",
                             "fit a model's point-confidence map (probability of lidar within 0.1 m) on validation"),
}

#: how ``radarsfd --help`` lists the subcommands: by what the person running them is doing
COMMAND_GROUPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("run and score a model", ("demo", "evaluate", "bag-replay", "export")),
    ("adapt a model to your room and radar (docs/adapt.md)", ("pairs-from-bag", "finetune")),
    ("make data", ("simulate", "sim-pairs", "build-demo-sample")),
    ("train and calibrate a model (docs/training.md)",
     ("train-autoencoder", "train", "train-decoder", "train-radar-encoder", "distill-unet", "distill-targets",
      "interpolate-unet", "calibrate-threshold", "calibrate-confidence")),
)


def grouped_help() -> str:
    """The subcommand list of ``radarsfd --help``, one titled block per group of :data:`COMMAND_GROUPS`."""
    width = max(len(name) for name in SUBCOMMANDS) + 2
    blocks = []
    for title, names in COMMAND_GROUPS:
        lines = [f"  {name:<{width}}{SUBCOMMANDS[name][1]}" for name in names]
        blocks.append(f"{title}:\n" + "\n".join(lines))
    return "\n\n".join(blocks) + "\n\n'radarsfd COMMAND --help' describes one command."


def build_parser(argv: Sequence[str]) -> tuple[argparse.ArgumentParser, object | None]:
    """Build the parser; only the chosen subcommand's module is imported."""
    parser = argparse.ArgumentParser(prog="radarsfd", usage="%(prog)s [-h] [--version] COMMAND ...", description="Single-frame mmWave radar densification (RadarSFD).",
                                     epilog=grouped_help(), formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--version", action="version", version=f"radarsfd {__version__} ({Path(__file__).resolve().parent})"
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", help=argparse.SUPPRESS)
    chosen = next((a for a in argv if not a.startswith("-")), None)
    module = None
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        p = sub.add_parser(name, prog=f"radarsfd {name}", description=help_text)  # no help=: the grouped epilog lists the commands
        if name == chosen:
            module = importlib.import_module(module_name)
            module.add_arguments(p)
    return parser, module


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` and run one subcommand; domain errors print one line and exit 2."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser, module = build_parser(argv)
    args = parser.parse_args(argv)
    try:
        return int(module.run(args) or 0)
    except RadarSFDError as err:
        print(f"radarsfd {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
