"""One fused occupancy grid in a target frame from several radars' grids (pure numpy, no ROS imports).

Each radar publishes a ``nav_msgs``-style grid in its own frame (:class:`geometry.OccupancyGridArray`:
int8 ``[row = y, col = x]``, -1 unknown, 0..100, ``origin_xy`` the corner of cell (0, 0)); a robot
with several radars wants one map a nav2 costmap can read. :class:`OccupancyFusion` keeps each
source's transform and latest grid and builds that map on demand.

Placement. ``target_from_source`` is tf2's ``T_target_source`` (:mod:`radarsfd_core.io.transforms`).
A radar's grid lies in its own x-y plane, which a mount with height and a small roll / pitch tilts
against the target's ground plane; the two planes are identified by taking each fused cell centre
``(x, y)`` at the source's height (``z = t_z`` in the target) into the source frame with the inverse
transform and keeping the source-frame ``x, y``:
``(x_s, y_s) = R[:2, :2].T @ (x - t_x, y - t_y)`` (the source-frame z is dropped). The height then
has no effect (the grid is taken to be at the radar's own height), yaw and translation are exact,
and a tilt ``theta`` puts a grid distance ``r`` along it at ``r / cos(theta)`` on the ground. A
radar measures range, which a tilt does not change, so an object at the radar's height lands about
``r * theta**2 / 2`` too far (6 mm at 10 m for 2 deg, 4 cm for 5 deg). The opposite direction (source cell
centres into fused cells) uses the inverse of this same 2-D map, so both agree. Mounts tilted more
than :data:`MAX_TILT_DEG` from horizontal are refused (the projection would stretch the grid more
than twice); upside-down mounts (roll 180 deg) are fine.

Per source, a fused cell takes the most occupied of the source's cells it overlaps: the source cell
under its centre and every source cell whose centre lands inside it, as
:func:`geometry.occupancy_from_polar` does for polar -> grid, so a one-cell-thin wall survives a
coarser or rotated fused grid; unknown (-1) source cells contribute nothing (-1 is below every
known value, so it wins the maximum only where the source knows none of the cells).

Combination: an inverse sensor model in octomap's terms, then log-odds with a 0.5 prior. A radar's
own grid reads > 50 on every cell holding a densified point (a hit:
:func:`radarsfd_core.postprocess.occupancy_probability` puts every such cell at 51 or more) and
0..50 on every other cell in view (a miss). A source value ``v`` becomes the probability
``p = clip(v / 100, miss, 0.5)`` for a miss (``v <= 50``) and ``p = clip(v / 100, hit, p_max)`` for
a hit (``v > 50``), the defaults octomap's ``prob_miss`` 0.4, ``prob_hit`` 0.7 and
``clamping_thres_max`` 0.97 (logit -0.41, 0.85 and 3.48). The fused cell is ``l = sum over the
sources that know the cell of logit(p)``, published as ``rint(100 * sigmoid(l))`` (0..100), -1
where no source knows the cell. A cell one radar sees free and another occupied is thus weighed,
not overwritten by whichever came last. With one source the output is ``p`` itself
(``sigmoid(logit(p)) = p``): its misses read 40..50 (0..40 all read 40), its hits 70..97 (51..70
all read 70, 98..100 read 97); 50 is no evidence either way.

Why a model and not the values as they are. A radar grid's miss is weak evidence: every in-view
cell without a return reads 0, including cells behind a wall (there is no ray casting) and surfaces
that reflect the beam away; a return is the evidence navigation needs. The shipped model's occupied
cells (measured on simulated radars) mostly read just above 50 (51..70: logit 0.04..0.85) while its
free cells read 0, so with one clamp for every value (octomap's (0.12, 0.97), 0 -> logit -1.99) a
wall one radar sees (60) and a second radar, seeing it one cell off, calls free (0) fused to 17:
the wall was gone. With the hit floor and the miss cap one hit against one miss stays occupied
(0.85 - 0.41 = 0.44 -> 61), against two misses it is about even (0.04 -> 51), three misses outvote
it (-0.37 -> 41); two hits read 84, a hit of 90 against a miss 86, two misses 31, three misses 23.
``p_max`` keeps a hit finite (0 and 1 are infinite log-odds: one radar would veto the others) and
caps what one radar can say.

Reading the grid in nav2. The costmap's ``lethal_cost_threshold`` (default 100), against which
its StaticLayer compares each known value, is never reached by one radar (``p_max`` caps it at 97),
nor by hits at the typical 70 short of seven radars agreeing; at or below 70 (e.g. 65) it marks a
lone radar's hits lethal, at or below 61 also a hit that one other radar calls a miss. With
``trinary_costmap`` (default true) every known value below the threshold is free space, so the
misses' 40..50 read free; with it false a value costs ``value / threshold * 254``, which puts
40..50 at 156..195 with a threshold of 65, far from free. nav2's map_saver in trinary mode saves
values at or below ``free_thresh_default * 100`` (default 0.25: 25) as free and at or above
``occupied_thresh_default * 100`` (default 0.65: 65) as occupied, the rest as unknown: one radar's
misses are saved as free only with ``free_thresh_default`` at 0.5 or more.

Cost. Every (source, transform, source-grid geometry) has index tables built once (cells grouped
by how many source cells they take, as in :class:`geometry.OccupancyLookup`), so a source's
per-cell values are one gather and a few row maxima; :meth:`OccupancyFusion.update` only validates
and copies, and :meth:`OccupancyFusion.fused` recomputes the sources updated since the last call
and sums every source's log-odds in source-name order (deterministic whatever the call order).
``OMP_NUM_THREADS=1 python benchmarks/bench_fusion.py --frames 300`` (``lscpu``: AMD EPYC, 2 cores
shared with other work, load ~1.9; numpy 2.4.6, Python 3.11), radars' default grids (0.05 m,
432 x 216 cells, 140 deg field of view, 4 mounts facing out, pitched 2 deg) into the default
400 x 400 grid, median (p95) ms of fused() with every source updated before it: 1 source 0.47
(0.51), 2 sources 0.70 (0.76), 4 sources 1.13 (1.22); after one of 4 updated 0.78; update() 0.007;
a source's tables ~13 ms, built once per transform and grid geometry.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from radarsfd_core.errors import BevFormatError, ConfigError, RadarSFDError
from radarsfd_core.radar.geometry import OccupancyGridArray, grouped_max

__all__ = ["DEFAULT_HIT", "DEFAULT_MISS", "DEFAULT_P_MAX", "MAX_CELLS", "MAX_TILT_DEG", "FusedGridSpec",
           "OccupancyFusion", "UnknownSourceError"]

#: the probability of a source value <= 50 (a miss) is at least this and at most 0.5: octomap's prob_miss
#: (module docstring: the inverse sensor model and why)
DEFAULT_MISS = 0.4
#: the probability of a source value > 50 (a hit) is at least this: octomap's prob_hit
DEFAULT_HIT = 0.7
#: and at most this: octomap's clamping_thres_max
DEFAULT_P_MAX = 0.97
#: the largest tilt of a radar's grid plane from the target's ground plane (module docstring)
MAX_TILT_DEG = 60.0
#: the largest fused grid accepted (e.g. 100 m x 100 m at 0.02 m): a typo in the resolution would
#: otherwise allocate gigabytes
MAX_CELLS = 25_000_000
#: tolerance on ``R.T @ R = I`` and the bottom row of a transform (float32 tf messages are ~1e-7 off)
_RIGID_TOL = 1e-6


class UnknownSourceError(RadarSFDError, KeyError):
    """A source name the fusion has never been given (the message names the known ones)."""

    def __str__(self) -> str:  # KeyError would print the message quoted
        return str(self.args[0]) if self.args else ""


class FusedGridSpec(NamedTuple):
    """The fused grid: resolution (m), extent (m) and the corner of cell (0, 0) in the target frame.

    ``origin_xy`` None centres the grid on the target frame's origin (a robot-centred map). The
    cell counts are ``ceil(size / resolution)`` (a size that is a whole number of cells to 1e-6 is
    taken as that number).
    """

    resolution_m: float = 0.05
    size_x_m: float = 20.0
    size_y_m: float = 20.0
    origin_xy: tuple[float, float] | None = None


class _Geometry(NamedTuple):
    """A grid's cells: ``shape`` (rows = y, cols = x), corner of cell (0, 0), resolution."""

    shape: tuple[int, int]
    origin_xy: tuple[float, float]
    resolution_m: float


class _Table(NamedTuple):
    """One source's index tables: fused cells grouped by the number ``k`` of source cells they take.

    Group ``g`` is a ``(k, n_g)`` block of flat source indices (a short set repeats its last
    member), the blocks one after the other in ``members``; ``cells`` lists the fused flat indices
    in the same order (ascending within a group), each once.
    """

    key: tuple
    cells: np.ndarray
    members: np.ndarray
    group_shapes: tuple[tuple[int, int], ...]


class _Contribution(NamedTuple):
    """A source's latest grid on the fused cells: the cells it knows and their log-odds."""

    known_cells: np.ndarray  # intp fused flat indices, ascending within groups, each once
    log_odds: np.ndarray  # float64, one per known cell


class _Source:
    """What the fusion keeps of one source."""

    __slots__ = ("transform", "grid", "geometry", "table", "contribution")

    def __init__(self) -> None:
        self.transform: np.ndarray | None = None
        self.grid: np.ndarray | None = None  # int8 flat, a private copy
        self.geometry: _Geometry | None = None
        self.table: _Table | None = None
        self.contribution: _Contribution | None = None


def _finite_float(value: object, what: str, error: type[RadarSFDError]) -> float:
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise error(f"{what}: expected a number, got {value!r}") from None
    if not math.isfinite(out):
        raise error(f"{what}: expected a finite number, got {value!r}")
    return out


def _pair(value: object, what: str, error: type[RadarSFDError], meaning: str = "an (x, y) pair of metres"
          ) -> tuple[float, float]:
    try:
        x, y = value  # type: ignore[misc]
    except (TypeError, ValueError):
        raise error(f"{what}: expected {meaning}, got {value!r}") from None
    return _finite_float(x, what, error), _finite_float(y, what, error)


def _resolve_spec(spec: FusedGridSpec) -> _Geometry:
    """The fused grid's cells, or ConfigError naming what is wrong with ``spec``."""
    if not isinstance(spec, FusedGridSpec):
        raise ConfigError(f"spec: expected a FusedGridSpec, got {type(spec).__name__}")
    res = _finite_float(spec.resolution_m, "spec.resolution_m", ConfigError)
    if res <= 0:
        raise ConfigError(f"spec.resolution_m: expected > 0 metres, got {spec.resolution_m!r}")
    counts = []
    for name in ("size_x_m", "size_y_m"):
        size = _finite_float(getattr(spec, name), f"spec.{name}", ConfigError)
        if size <= 0:
            raise ConfigError(f"spec.{name}: expected > 0 metres, got {size!r}")
        counts.append(max(1, int(math.ceil(size / res - 1e-6))))
    n_x, n_y = counts
    if n_x * n_y > MAX_CELLS:
        raise ConfigError(f"spec: {n_x} x {n_y} cells is more than MAX_CELLS = {MAX_CELLS} (resolution_m {res})")
    if spec.origin_xy is None:
        origin = (-n_x * res / 2.0, -n_y * res / 2.0)
    else:
        origin = _pair(spec.origin_xy, "spec.origin_xy", ConfigError)
    return _Geometry((n_y, n_x), origin, res)


def _check_sensor_model(miss: object, hit: object, p_max: object) -> tuple[float, float, float]:
    """``(miss, hit, p_max)`` as floats, ``0 < miss <= 0.5 < hit <= p_max < 1``; ConfigError naming a bad one."""
    miss_, hit_, p_max_ = (_finite_float(v, name, ConfigError) for v, name in ((miss, "miss"), (hit, "hit"),
                                                                              (p_max, "p_max")))
    if not 0.0 < miss_ <= 0.5:
        raise ConfigError(f"miss: expected 0 < miss <= 0.5 (a miss is at most even odds; 0 is an infinite log-odds), "
                          f"got {miss!r}")
    if not 0.5 < hit_ < 1.0:
        raise ConfigError(f"hit: expected 0.5 < hit < 1 (a hit is better than even odds), got {hit!r}")
    if not p_max_ < 1.0:
        raise ConfigError(f"p_max: expected p_max < 1 (1 is an infinite log-odds), got {p_max!r}")
    if hit_ > p_max_:
        raise ConfigError(f"hit = {hit!r} is above p_max = {p_max!r}: expected hit <= p_max (p_max caps every hit)")
    return miss_, hit_, p_max_


def _value_log_odds(miss: float, hit: float, p_max: float) -> np.ndarray:
    """The log-odds of every source value 0..100 under the inverse sensor model (module docstring)."""
    values = np.arange(101)
    p = np.where(values <= 50, np.clip(values / 100.0, miss, 0.5), np.clip(values / 100.0, hit, p_max))
    return np.log(p) - np.log1p(-p)


def _check_transform(source: str, transform: object) -> np.ndarray:
    """A finite rigid 4 x 4 ``T_target_source`` as a float64 copy, or ConfigError naming the problem."""
    try:
        t = np.array(transform, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"transform of {source!r}: expected a 4 x 4 matrix, got {type(transform).__name__}") from None
    if t.shape != (4, 4):
        raise ConfigError(f"transform of {source!r}: expected a 4 x 4 matrix, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ConfigError(f"transform of {source!r}: contains NaN or infinite values")
    if np.max(np.abs(t[3] - (0.0, 0.0, 0.0, 1.0))) > _RIGID_TOL:
        raise ConfigError(f"transform of {source!r}: bottom row must be (0, 0, 0, 1), got {tuple(t[3])}")
    rot = t[:3, :3]
    error = float(np.max(np.abs(rot.T @ rot - np.eye(3))))
    if error > _RIGID_TOL:
        raise ConfigError(f"transform of {source!r}: not rigid, the rotation block is off orthonormal by {error:.3g} "
                          "(a scale or shear)")
    if np.linalg.det(rot) < 0:
        raise ConfigError(f"transform of {source!r}: not rigid, the rotation block is a reflection (det -1)")
    tilt = math.degrees(math.acos(min(1.0, abs(float(rot[2, 2])))))
    if tilt > MAX_TILT_DEG:
        raise ConfigError(f"transform of {source!r}: the grid plane is tilted {tilt:.1f} deg from horizontal, "
                          f"more than MAX_TILT_DEG = {MAX_TILT_DEG}: it cannot be laid on the ground plane")
    t[3] = (0.0, 0.0, 0.0, 1.0)
    t.setflags(write=False)
    return t


def _check_grid(source: str, grid: object) -> tuple[np.ndarray, _Geometry]:
    """A private int8 flat copy of a source grid and its geometry, or BevFormatError naming the problem."""
    what = f"grid of {source!r}"
    try:
        data, resolution, origin = grid.data, grid.resolution_m, grid.origin_xy  # type: ignore[attr-defined]
    except AttributeError:
        raise BevFormatError(f"{what}: expected an OccupancyGridArray, got {type(grid).__name__}") from None
    arr = np.asarray(data)
    if arr.ndim != 2 or arr.size == 0:
        raise BevFormatError(f"{what}: expected a non-empty 2-D [rows = y, cols = x] array, got shape {arr.shape}")
    if arr.dtype.kind not in "iu":
        raise BevFormatError(f"{what}: expected integer occupancy values (int8), got dtype {arr.dtype}")
    low, high = int(arr.min()), int(arr.max())
    if low < -1 or high > 100:
        bad = int(np.count_nonzero((arr < -1) | (arr > 100)))
        raise BevFormatError(f"{what}: {bad} values outside -1 (unknown) .. 100, range {low} .. {high}")
    res = _finite_float(resolution, f"{what}: resolution_m", BevFormatError)
    if res <= 0:
        raise BevFormatError(f"{what}: resolution_m must be > 0, got {resolution!r}")
    flat = np.array(arr, dtype=np.int8, order="C").reshape(-1)  # a copy: the caller may reuse its buffer
    corner = _pair(origin, f"{what}: origin_xy", BevFormatError)
    return flat, _Geometry((int(arr.shape[0]), int(arr.shape[1])), corner, res)


def _floor_index(coord: np.ndarray, origin: float, resolution: float, count: int) -> tuple[np.ndarray, np.ndarray]:
    """The cell index of each coordinate along one axis and whether it lies inside ``0 .. count - 1``."""
    index = np.floor((coord - origin) / resolution)
    inside = (index >= 0) & (index < count)
    return np.where(inside, index, 0).astype(np.intp), inside


def _build_table(fused: _Geometry, transform: np.ndarray, src: _Geometry, key: tuple) -> _Table:
    """The index tables of one source (module docstring: placement and the per-cell set)."""
    (f_rows, f_cols), (fox, foy), fres = fused
    (s_rows, s_cols), (sox, soy), sres = src
    to_src = transform[:2, :2].T  # (x_s, y_s) = to_src @ (x - t_x, y - t_y), the source's height cancelling
    to_fused = np.linalg.inv(to_src)
    t_xy = transform[:2, 3]
    # the source grid's footprint in the fused grid (its corners), one cell of margin: only those centres are mapped
    corners = np.array([[sox, soy], [sox + s_cols * sres, soy], [sox, soy + s_rows * sres],
                        [sox + s_cols * sres, soy + s_rows * sres]])
    foot = corners @ to_fused.T + t_xy
    c0, c1 = (np.clip(np.floor((np.array([foot[:, 0].min(), foot[:, 0].max()]) - fox) / fres) + (-1, 2), 0, f_cols)
              .astype(np.intp))
    r0, r1 = (np.clip(np.floor((np.array([foot[:, 1].min(), foot[:, 1].max()]) - foy) / fres) + (-1, 2), 0, f_rows)
              .astype(np.intp))
    # (a) the source cell under each fused cell centre
    dx = fox + (np.arange(c0, c1) + 0.5) * fres - t_xy[0]
    dy = foy + (np.arange(r0, r1) + 0.5) * fres - t_xy[1]
    xs = to_src[0, 0] * dx[None, :] + to_src[0, 1] * dy[:, None]
    ys = to_src[1, 0] * dx[None, :] + to_src[1, 1] * dy[:, None]
    col, col_in = _floor_index(xs, sox, sres, s_cols)
    row, row_in = _floor_index(ys, soy, sres, s_rows)
    hit = (col_in & row_in).ravel()
    fused_flat = (np.arange(r0, r1)[:, None] * f_cols + np.arange(c0, c1)[None, :]).ravel()
    cell_a, src_a = fused_flat[hit], (row * s_cols + col).ravel()[hit]
    # (b) the fused cell each source cell centre lands in
    sx = sox + (np.arange(s_cols) + 0.5) * sres
    sy = soy + (np.arange(s_rows) + 0.5) * sres
    x = to_fused[0, 0] * sx[None, :] + to_fused[0, 1] * sy[:, None] + t_xy[0]
    y = to_fused[1, 0] * sx[None, :] + to_fused[1, 1] * sy[:, None] + t_xy[1]
    fcol, fcol_in = _floor_index(x, fox, fres, f_cols)
    frow, frow_in = _floor_index(y, foy, fres, f_rows)
    hit = (fcol_in & frow_in).ravel()
    cell_b, src_b = (frow * f_cols + fcol).ravel()[hit], np.flatnonzero(hit)
    # unique (cell, source cell) pairs sorted by cell, the cells grouped by set size
    n_src = s_rows * s_cols
    pairs = np.unique(np.concatenate([cell_a, cell_b]).astype(np.int64) * n_src + np.concatenate([src_a, src_b]))
    pair_cell, pair_src = pairs // n_src, pairs % n_src
    cells, starts, counts = np.unique(pair_cell, return_index=True, return_counts=True)
    size_class = np.where(counts <= 8, counts, 1 << np.ceil(np.log2(np.maximum(counts, 1))).astype(np.int64))
    order, blocks, shapes = [], [], []
    for k in np.unique(size_class):
        sel = np.flatnonzero(size_class == k)
        slots = np.minimum(np.arange(k)[:, None], counts[sel][None, :] - 1)  # (k, n_g), repeat the last member
        blocks.append(pair_src[starts[sel][None, :] + slots].astype(np.intp).ravel())
        order.append(cells[sel])
        shapes.append((int(k), int(sel.size)))
    empty = np.zeros(0, dtype=np.intp)
    table = _Table(key, np.concatenate(order).astype(np.intp) if order else empty,
                   np.concatenate(blocks) if blocks else empty, tuple(shapes))
    for array in (table.cells, table.members):
        array.setflags(write=False)
    return table


def _cell_values(grid: np.ndarray, table: _Table) -> np.ndarray:
    """int8 per fused cell of ``table.cells``: the largest of its source cells (-1 where all are unknown)."""
    return grouped_max(grid, table.members, table.group_shapes, len(table.cells))


class OccupancyFusion:
    """The latest grid and transform of every source, fused on demand (module docstring: semantics, cost).

    A source is named by the first :meth:`set_transform` or :meth:`update` that names it. A source
    with a grid but no transform yet contributes nothing until its transform arrives (the grid is
    kept and placed then), so the node may start before tf has every mount.
    """

    def __init__(self, spec: FusedGridSpec, *, miss: float = DEFAULT_MISS, hit: float = DEFAULT_HIT,
                 p_max: float = DEFAULT_P_MAX) -> None:
        self._spec = spec
        self._grid = _resolve_spec(spec)
        self._sensor_model = _check_sensor_model(miss, hit, p_max)
        self._log_odds = _value_log_odds(*self._sensor_model)  # of every cell value 0..100
        self._sources: dict[str, _Source] = {}
        self._fused: np.ndarray | None = None  # the last fused data, while nothing changed

    @property
    def spec(self) -> FusedGridSpec:
        """The spec the fusion was made with."""
        return self._spec

    @property
    def sensor_model(self) -> tuple[float, float, float]:
        """``(miss, hit, p_max)``: a miss's probability is in ``[miss, 0.5]``, a hit's in ``[hit, p_max]``."""
        return self._sensor_model

    def _source(self, source: str, create: bool) -> _Source:
        if not isinstance(source, str) or not source:
            raise ConfigError(f"source: expected a non-empty name, got {source!r}")
        entry = self._sources.get(source)
        if entry is None:
            if not create:
                raise UnknownSourceError(f"unknown source {source!r}; known sources: {sorted(self._sources)}")
            entry = self._sources[source] = _Source()
        return entry

    def set_transform(self, source: str, target_from_source: np.ndarray) -> bool:
        """Set ``T_target_source`` (4 x 4, rigid, finite; ConfigError otherwise); True when it changed.

        A change (exact comparison: a static tf gives the same numbers each time) drops the source's
        tables, rebuilt at the next :meth:`fused` or :meth:`coverage`.
        """
        transform = _check_transform(source, target_from_source)
        entry = self._source(source, create=True)
        if entry.transform is not None and np.array_equal(entry.transform, transform):
            return False
        entry.transform, entry.table, entry.contribution = transform, None, None
        self._fused = None
        return True

    def has_transform(self, source: str) -> bool:
        """Whether ``source`` has a transform (False for a name never seen)."""
        entry = self._sources.get(source)
        return entry is not None and entry.transform is not None

    def update(self, source: str, grid: OccupancyGridArray) -> None:
        """Make ``grid`` (in the source's own frame) the source's latest; BevFormatError on a malformed grid.

        Only validates and copies: the placement is done by the next :meth:`fused`.
        """
        flat, geometry = _check_grid(source, grid)
        entry = self._source(source, create=True)
        entry.grid, entry.geometry, entry.contribution = flat, geometry, None
        self._fused = None

    def forget(self, source: str) -> None:
        """Drop the source's latest grid (e.g. it went stale), keeping its transform and tables.

        UnknownSourceError (a KeyError) for a name never given, naming the known sources.
        """
        entry = self._source(source, create=False)
        if entry.grid is not None:
            entry.grid, entry.geometry, entry.contribution = None, None, None
            self._fused = None

    def _contribution(self, entry: _Source) -> _Contribution | None:
        """The source's latest grid on the fused cells (None without a grid or a transform), cached."""
        if entry.grid is None or entry.transform is None:
            return None
        if entry.contribution is None:
            key = (entry.transform.tobytes(), entry.geometry)
            if entry.table is None or entry.table.key != key:
                entry.table = _build_table(self._grid, entry.transform, entry.geometry, key)
            values = _cell_values(entry.grid, entry.table)
            known = values >= 0
            entry.contribution = _Contribution(entry.table.cells[known], self._log_odds.take(values[known]))
        return entry.contribution

    def fused(self) -> OccupancyGridArray:
        """The fused grid in the target frame (a new array each call; -1 where no source knows a cell)."""
        if self._fused is None:
            n_rows, n_cols = self._grid.shape
            total = np.zeros(n_rows * n_cols, dtype=np.float64)
            known = np.zeros(n_rows * n_cols, dtype=bool)
            for name in sorted(self._sources):  # a fixed order: the float sum does not depend on call order
                part = self._contribution(self._sources[name])
                if part is not None:
                    total[part.known_cells] += part.log_odds  # a source's cells are distinct
                    known[part.known_cells] = True
            np.negative(total, out=total)
            np.exp(total, out=total)
            total += 1.0
            np.divide(100.0, total, out=total)
            np.rint(total, out=total)
            data = total.astype(np.int8)
            data[~known] = -1
            self._fused = data.reshape(n_rows, n_cols)
        return OccupancyGridArray(data=self._fused.copy(), resolution_m=self._grid.resolution_m,
                                  origin_xy=self._grid.origin_xy)

    def coverage(self) -> dict[str, int]:
        """Fused cells each source's latest grid knows (0 without a grid or a transform), by source name."""
        out = {}
        for name in sorted(self._sources):
            part = self._contribution(self._sources[name])
            out[name] = 0 if part is None else int(part.known_cells.size)
        return out
