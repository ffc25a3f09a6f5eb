"""Render what a user sees in RViz from a bag of densify_node's outputs (rviz2 itself is not needed).

Reads ``/radarsfd/points`` (PointCloud2 x y z intensity), ``/radarsfd/occupancy`` (OccupancyGrid)
and ``/radarsfd/bev`` (Image 32FC1) of one frame, with rosbags, and draws the RViz view of the
shipped config (top-down: the grid in RViz's "map" colours, the points coloured by confidence)
next to the BEV image panel; with ``--input-bag`` the recorded lidar of the same stamp is drawn
for comparison. Output bags come from ``bag_replay BAG --write-bag OUT`` (the node's frame path)
or ``ros2 bag record /radarsfd/points /radarsfd/occupancy /radarsfd/bev`` on a live node::

    radarsfd simulate --out /tmp/corridor --frames 12 --seed 0
    bag_replay /tmp/corridor --out /tmp/replay --write-bag /tmp/replay_outputs
    python benchmarks/render_ros_outputs.py /tmp/replay_outputs --input-bag /tmp/corridor --out /tmp/corridor.png

``--real-sample I`` renders frame I of the real RadarHD sample shipped in the package instead (the
README's picture): the frame goes through ``FrameProcessor.densify_bev`` (the node's ``radar/heatmap``
path) with the shipped model, its outputs are written as the node's messages into a bag and read back
from it as above, and the real radar input and the real lidar of the same frame are drawn beside them::

    python benchmarks/render_ros_outputs.py --real-sample 50 --out docs/results/ros_outputs.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

TOPICS = {"points": "/radarsfd/points", "occupancy": "/radarsfd/occupancy", "bev": "/radarsfd/bev"}


def _stamp(msg) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def _cloud_xyzi(msg) -> np.ndarray:
    names = {f.name: f.offset for f in msg.fields}
    raw = np.frombuffer(bytes(msg.data), np.uint8).reshape(-1, msg.point_step)
    cols = [raw[:, names[n]:names[n] + 4].copy().view("<f4")[:, 0] for n in ("x", "y", "z")]
    cols.append(raw[:, names["intensity"]:names["intensity"] + 4].copy().view("<f4")[:, 0]
                if "intensity" in names else np.ones(len(raw), np.float32))
    return np.stack(cols, axis=1)


def read_frame(bag: Path, index: int) -> dict:
    """The index-th stamp that has all three output topics: points (N, 4), grid, its extent, the BEV."""
    from rosbags.highlevel import AnyReader

    from radarsfd_core.io.bags import bag_typestore

    by_stamp: dict[int, dict] = {}
    with AnyReader([bag], default_typestore=bag_typestore()) as reader:
        conns = [c for c in reader.connections if c.topic in TOPICS.values()]
        missing = set(TOPICS.values()) - {c.topic for c in conns}
        if missing:
            sys.exit(f"render_ros_outputs: {bag} lacks {sorted(missing)}")
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            by_stamp.setdefault(_stamp(msg), {})[conn.topic] = msg
    stamps = sorted(s for s, topics in by_stamp.items() if len(topics) == 3)
    if not stamps:
        sys.exit(f"render_ros_outputs: no stamp in {bag} has points, occupancy and bev")
    stamp = stamps[min(index, len(stamps) - 1)]
    frame = by_stamp[stamp]
    grid_msg, bev_msg = frame[TOPICS["occupancy"]], frame[TOPICS["bev"]]
    info = grid_msg.info
    grid = np.asarray(grid_msg.data, np.int8).reshape(info.height, info.width)
    x0, y0 = info.origin.position.x, info.origin.position.y
    extent = (x0, x0 + info.width * info.resolution, y0, y0 + info.height * info.resolution)
    bev = np.frombuffer(bytes(bev_msg.data), "<f4").reshape(bev_msg.height, bev_msg.width)
    return {"stamp": stamp, "points": _cloud_xyzi(frame[TOPICS["points"]]), "grid": grid, "extent": extent,
            "bev": bev, "frame_id": grid_msg.header.frame_id, "n_frames": len(stamps)}


def read_lidar(bag: Path, stamp: int, topic: str = "/lidar/points") -> np.ndarray | None:
    """The lidar cloud of the input bag nearest to ``stamp`` (its own frame; the simulator mounts both at the origin)."""
    from rosbags.highlevel import AnyReader

    from radarsfd_core.io.bags import bag_typestore

    best = None
    with AnyReader([bag], default_typestore=bag_typestore()) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            if best is None or abs(_stamp(msg) - stamp) < abs(_stamp(best) - stamp):
                best = msg
    return None if best is None else _cloud_xyzi(best)


def real_sample_frame(index: int, workdir: Path) -> tuple[dict, np.ndarray, np.ndarray, str]:
    """Frame ``index`` of the shipped real sample through the node's per-frame path and its output messages.

    Returns the frame as :func:`read_frame` reads it from the written bag, the radar input's and the
    lidar's points (x, y, value) and a caption naming the frame and the model.
    """
    from radarsfd_core.eval.metrics import score_polar_pair
    from radarsfd_core.eval.real_sample import sample_pairs
    from radarsfd_core.frame_processing import FrameProcessor
    from radarsfd_core.io.bag_writer import NodeOutputBagWriter
    from radarsfd_core.io.datasets.radarhd import load_png
    from radarsfd_core.radar.geometry import polar_image_to_points

    pairs = sample_pairs()
    if not 0 <= index < len(pairs):
        sys.exit(f"render_ros_outputs: --real-sample must be in 0..{len(pairs) - 1}, got {index}")
    pair = pairs[index]
    radar, lidar = load_png(pair.radar_path), load_png(pair.lidar_path)
    processor = FrameProcessor(dtype="float32")
    result = processor.densify_bev(radar)
    stamp_ns = 1_700_000_000_000_000_000 + pair.index * 50_000_000  # the radar's 20 Hz frame clock
    bag = workdir / "outputs"
    with NodeOutputBagWriter(bag) as writer:
        writer.write_frame(stamp_ns, "radar", result.points, result.intensity, result.occupancy, result.bev)
    frame = read_frame(bag, 0)
    radar_xy, radar_v = polar_image_to_points(radar, 0, return_values=True)
    lidar_xy = polar_image_to_points(lidar, 0)
    score = score_polar_pair(result.polar_uint8, lidar)
    caption = (f"real RadarHD frame (test trajectory {pair.traj}, index {pair.index}): model {processor.model_name}, "
               f"{processor.backend.name} {processor.precision}; this frame CD {score.cd:.3f} m, MHD {score.mhd:.3f} m")
    radar_pts = np.column_stack([radar_xy, radar_v / 255.0])
    return frame, radar_pts, np.column_stack([lidar_xy, np.ones(len(lidar_xy))]), caption


def render(frame: dict, out: Path, lidar: np.ndarray | None = None, radar: np.ndarray | None = None,
           caption: str | None = None, show_bev: bool = True) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    panels = 1 + show_bev + (lidar is not None) + (radar is not None)
    size = (5.2 * panels, 5.0) if show_bev else (3.4 * panels + 1.0, 5.6)  # top-down panels are tall (x 0..e, y -e..e)
    fig, axes = plt.subplots(1, panels, figsize=size, constrained_layout=True)
    if radar is not None:  # the model's input first: what the radar alone gives
        ax, axes = axes[0], axes[1:]
        ax.set_facecolor((0.19, 0.19, 0.19))
        ax.scatter(radar[:, 0], radar[:, 1], c=radar[:, 2], s=4.0, cmap="magma", vmin=0, vmax=1, linewidths=0)
        ax.set(xlim=frame["extent"][:2], ylim=frame["extent"][2:], aspect="equal", xlabel="x forward, m",
               ylabel="y left, m", title=f"radar input (one frame, {len(radar)} cells)")
        ax.plot([0], [0], marker=(3, 0, -90), ms=10, color="red")
    ax = axes[0]
    # RViz "map" scheme: unknown mid grey, free light, occupied dark
    shade = np.where(frame["grid"] < 0, 0.45, 1.0 - 0.85 * np.clip(frame["grid"], 0, 100) / 100.0)
    ax.set_facecolor((0.19, 0.19, 0.19))  # the config's background
    ax.imshow(shade, origin="lower", extent=frame["extent"], cmap="gray", vmin=0, vmax=1, interpolation="nearest")
    pts = frame["points"]
    sc = ax.scatter(pts[:, 0], pts[:, 1], c=pts[:, 3], s=1.5, cmap="turbo", vmin=0, vmax=1, linewidths=0)
    fig.colorbar(sc, ax=ax, fraction=0.046, pad=0.02, label="point confidence (PointCloud2 intensity)")
    ax.set(xlabel="x forward, m", ylabel="y left, m", aspect="equal",
           title=f"/radarsfd/points on /radarsfd/occupancy\n{len(pts)} points, frame '{frame['frame_id']}'")
    ax.plot([0], [0], marker=(3, 0, -90), ms=10, color="red")
    if show_bev:
        ax, axes = axes[1], axes[1:]
    else:
        ax = None
    if ax is not None:
        ax.imshow(frame["bev"], cmap=ListedColormap(plt.get_cmap("gray")(np.linspace(0, 1, 256))), vmin=0, vmax=1,
                  aspect="auto", origin="upper", extent=(-90, 90, 10.8, 0))
        ax.set(xlabel="azimuth, deg (left = right of the radar)", ylabel="range, m",
               title=f"/radarsfd/bev (32FC1, {frame['bev'].shape[0]} x {frame['bev'].shape[1]})")
    if lidar is not None:
        ax = axes[1]
        ax.set_facecolor((0.19, 0.19, 0.19))
        ax.scatter(lidar[:, 0], lidar[:, 1], s=1.0, color="white", linewidths=0)
        ax.set(xlim=frame["extent"][:2], ylim=frame["extent"][2:], aspect="equal", xlabel="x forward, m",
               ylabel="y left, m", title="lidar, for comparison (not an input)")
    fig.suptitle(caption or f"densify_node outputs, stamp {frame['stamp'] / 1e9:.3f} s", fontsize=11)
    fig.savefig(out, dpi=110)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("bag", type=Path, nargs="?", help="bag with /radarsfd/points, /radarsfd/occupancy, /radarsfd/bev")
    p.add_argument("--real-sample", type=int, default=None, metavar="I",
                   help="render frame I of the shipped real RadarHD sample through the node's path instead of a bag")
    p.add_argument("--frame", type=int, default=0, help="which output frame (default 0)")
    p.add_argument("--input-bag", type=Path, default=None, help="the input bag, to draw its lidar")
    p.add_argument("--out", type=Path, required=True, help="PNG to write")
    args = p.parse_args(argv)
    if args.real_sample is not None:
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            frame, radar, lidar, caption = real_sample_frame(args.real_sample, Path(tmp))
        render(frame, args.out, lidar, radar, caption, show_bev=False)
        print(f"wrote {args.out}: {caption}, {len(frame['points'])} points")
        return 0
    if args.bag is None:
        p.error("give a bag of the node's outputs, or --real-sample I")
    frame = read_frame(args.bag, args.frame)
    lidar = read_lidar(args.input_bag, frame["stamp"]) if args.input_bag else None
    render(frame, args.out, lidar)
    print(f"wrote {args.out}: frame {args.frame} of {frame['n_frames']}, {len(frame['points'])} points")
    return 0


if __name__ == "__main__":
    sys.exit(main())
