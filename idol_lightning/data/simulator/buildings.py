"""Buildings: corridor floor plans and their static magnetic field (docs/data.md, "Building magnetic field").

Each building lives in its own *building frame* (z up, floor at z = 0, corridors along x and y);
``BUILDING_YAW`` rotates it about z into the dataset's shared world frame. The magnetic field is
the Earth's (about 50 µT, inclination about 60°, pointing to magnetic north at a building-specific
heading) plus a few large hot spots (lifts, machinery) as magnetic dipoles,
``B = µ0/4π · (3 r̂ (m·r̂) − m) / r³``, and the building's steel. In the default ``"dipoles"``
model that steel is point dipoles along the walls of every corridor; the opt-in ``"structural"``
model builds it from extended sources instead (``magnetic_sources``): the rebar mesh of the floor
and ceiling slabs as magnetised sheets, steel columns and beams as magnetised rods (induced along
the Earth field plus remanence), and DC conduits as Biot–Savart current loops. Either field is
evaluated once on a 3-D grid around the walking height and interpolated trilinearly. Everything
is deterministic given ``(number, seed, field)``; the structure draws from its own random stream,
so both models share the floor plan, the Earth field and the hot spots.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from idol_lightning.data.idol_layout import BUILDING_YAW
from idol_lightning.data.simulator.magnetic_sources import (
    MU0_OVER_4PI, line_current_field, magnetised_chain_field, sheet_field,
)

FIELD_MODELS = ("dipoles", "structural")
GRID_STEP = 0.3  # m, horizontal spacing of the field grid
GRID_Z = np.arange(0.4, 2.01, 0.2)  # m, heights of the field grid (device heights)
DIPOLE_CUTOFF = 6.0  # m, a dipole's field is tapered smoothly to zero at this distance


@dataclass(frozen=True)
class BuildingSpec:
    """Shape and magnetic character of one building."""

    size: tuple[float, float]  # m, extent of the corridor grid along building x and y
    grid: tuple[int, int]  # corridor crossings along x and y
    keep: float  # share of grid edges that are corridors (the rest are walls)
    corridor_width: float  # m
    turn_sigma: float  # s, time scale over which corners are rounded (sharp ≈ 0.3, rounded ≈ 1)
    dipole_spacing: float  # m, mean spacing of steel dipoles along each wall
    dipole_moment: float  # A·m², median dipole moment
    hot_spots: int  # large dipoles at corridor crossings
    hot_spot_moment: float  # A·m²


BUILDING_SPECS: dict[int, BuildingSpec] = {
    1: BuildingSpec((64.0, 40.0), (5, 4), 0.75, 2.4, 0.30, 4.0, 300.0, 3, 1500.0),
    2: BuildingSpec((180.0, 96.0), (7, 4), 0.60, 3.0, 1.00, 3.0, 400.0, 6, 2500.0),
    3: BuildingSpec((38.0, 30.0), (4, 4), 0.80, 2.0, 0.45, 3.0, 220.0, 4, 1500.0),
}


# The "structural" model's steel (docs/data.md, "Building magnetic field"): parameters of construction,
# assumed, except the slab remanence, calibrated against a published survey
# (magnetic_statistics.calibrate_slab_remanence).
STEEL_MU_R = 200.0  # relative permeability of mild steel in the Earth's field (assumed)
FLOOR_TO_CEILING = 3.0  # m, storey height (the ceiling slab's underside)
SLAB_COVER = 0.04  # m, depth of the rebar mesh under the floor surface and above the ceiling surface
REBAR_STEEL = np.pi * 0.012**2 / 4.0 / 0.2  # m, steel per area of each bar direction: Ø12 mm bars every 0.2 m
SLAB_REMANENCE = 14.7  # A, rms remanent moment per area of a slab, per in-plane component (calibrated)
SLAB_REMANENCE_LENGTH = 1.0  # m, correlation length of that remanence (calibrated)
SLAB_OVERHANG = 4.0  # m, slabs reach this far beyond the field grid
MEMBER_WIDTH = 0.3  # m, width of a column or beam (its demagnetisation)
MEMBER_REMANENCE = 5000.0  # A/m, rms remanent magnetisation of a column storey or beam bay (assumed)
STOREYS = 5  # storeys a column runs through (ours in the middle), so that its far ends are far
LINE_CUTOFF = 5.0  # m, a member's or conduit's field is tapered smoothly to zero at this distance
WALK_BAND = 1.5  # m beyond a corridor's side: members' and conduits' fields are computed only this near


@dataclass(frozen=True)
class StructuralSpec:
    """Extended steel and DC wiring of one building (the ``"structural"`` field model)."""

    column_spacing: float  # m, bay length between columns along a corridor
    column_steel: float  # m², steel cross-section of a column
    beam_steel: float  # m², steel cross-section of a beam
    conduit_share: float  # share of corridors with a DC conduit loop under the ceiling
    conduit_current: float  # A, largest current in a conduit loop


STRUCTURAL_SPECS: dict[int, StructuralSpec] = {
    1: StructuralSpec(6.0, 0.003, 0.002, 0.3, 10.0),  # reinforced concrete frame (8 Ø22 bars per column)
    2: StructuralSpec(7.5, 0.015, 0.008, 0.3, 20.0),  # steel frame (HE-300-like columns)
    3: StructuralSpec(5.0, 0.003, 0.002, 0.3, 5.0),  # reinforced concrete frame
}


@dataclass(frozen=True)
class Building:
    """A floor plan (corridor graph) with its magnetic field, in the building frame."""

    number: int
    nodes: np.ndarray  # (M, 2) m, corridor crossings and ends
    edges: np.ndarray  # (E, 2) int, corridors between nodes
    corridor_width: float  # m
    turn_sigma: float  # s
    earth_field: np.ndarray  # (3,) µT, undisturbed field
    grid_origin: np.ndarray  # (3,) m, position of field sample [0, 0, 0]
    grid_step: np.ndarray  # (3,) m
    field_grid: np.ndarray  # (nx, ny, nz, 3) µT, total field on the grid
    field_model: str = "dipoles"  # one of FIELD_MODELS

    @property
    def yaw(self) -> float:
        """Rotation (rad, about z) from this building's frame into the shared world frame."""
        return float(BUILDING_YAW[self.number])

    @property
    def extent(self) -> tuple[float, float]:
        """Size (m) of the floor plan along its x and y."""
        span = self.nodes.max(axis=0) - self.nodes.min(axis=0)
        return float(span[0]), float(span[1])

    @property
    def corridor_length(self) -> float:
        """Total corridor length (m)."""
        return float(np.linalg.norm(self.nodes[self.edges[:, 1]] - self.nodes[self.edges[:, 0]], axis=1).sum())

    def field(self, p: np.ndarray) -> np.ndarray:
        """Magnetic field (µT, building frame) at positions ``p (N, 3)`` (m, building frame)."""
        u = (np.asarray(p, dtype=np.float64) - self.grid_origin) / self.grid_step
        hi = np.array(self.field_grid.shape[:3]) - 1
        u = np.clip(u, 0.0, hi - 1e-9)
        i0 = np.floor(u).astype(np.int64)
        w = u - i0
        out = np.zeros((len(u), 3))
        g = self.field_grid
        for dx in (0, 1):
            wx = w[:, 0] if dx else 1.0 - w[:, 0]
            for dy in (0, 1):
                wy = w[:, 1] if dy else 1.0 - w[:, 1]
                for dz in (0, 1):
                    wz = w[:, 2] if dz else 1.0 - w[:, 2]
                    out += (wx * wy * wz)[:, None] * g[i0[:, 0] + dx, i0[:, 1] + dy, i0[:, 2] + dz]
        return out

    def to_world(self, p: np.ndarray) -> np.ndarray:
        """Rotate building-frame vectors ``(..., 2 or 3)`` into the shared world frame."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        p = np.asarray(p, dtype=np.float64)
        out = p.copy()
        out[..., 0] = c * p[..., 0] - s * p[..., 1]
        out[..., 1] = s * p[..., 0] + c * p[..., 1]
        return out


#: The site's undisturbed field, ``data.simulate.site``: ranges (µT, inclination °) drawn uniformly.
#: ``default``: 48–52 µT, 58–64° (mid-latitude Europe and North America, the World Magnetic Model).
#: ``tyrex_room``: 40–45 µT, 55–61°, the room of the Tyrex LG Nexus 5 recordings: the range of the
#: per-file estimates from its ``train/`` NoDist files (40.0–44.8 µT, 55.4–60.4°; docs/real_phones.md)
#: and its README's 42 µT, 58.9° over all NoDist files (a property of the room, not a score).
SITE_FIELDS: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {
    "default": ((48.0, 52.0), (58.0, 64.0)),
    "tyrex_room": ((40.0, 45.0), (55.0, 61.0)),
}


def check_site(site: str) -> str:
    """``site`` if it is one of :data:`SITE_FIELDS`; else a :class:`ValueError` naming the choices."""
    if site not in SITE_FIELDS:
        raise ValueError(f"site={site!r} (data.simulate.site, idol-data simulate --site) is not a site field; "
                         f"choose one of {', '.join(SITE_FIELDS)}")
    return site


#: Where magnetic north lies, ``data.simulate.north``: ``random`` at a random heading in each building
#: (the files written before north could be chosen); ``enu`` along +y of the shared world frame (east,
#: north, up), as in the Tyrex recordings' Qualisys world and Android's rotation-vector world.
NORTH_MODES = ("random", "enu")


def check_north(north: str) -> str:
    """``north`` if it is one of :data:`NORTH_MODES`; else a :class:`ValueError` naming the choices."""
    if north not in NORTH_MODES:
        raise ValueError(f"north={north!r} (data.simulate.north, idol-data simulate --north) is not a north "
                         f"mode; choose one of {', '.join(NORTH_MODES)}")
    return north


def earth_field(rng: np.random.Generator, site: str = "default", north: str = "random",
                building_yaw: float = 0.0) -> np.ndarray:
    """Earth field (µT, building frame) of ``site`` (:data:`SITE_FIELDS`; ``default`` 48–52 µT,
    inclination 58–64°). ``north`` (:data:`NORTH_MODES`): ``random`` north at a random heading in the
    building frame; ``enu`` north along +y of the shared world frame, i.e. at heading
    ``π/2 − building_yaw`` (rad) in the building frame, which ``building_yaw`` (``BUILDING_YAW``)
    rotates into the world. Every site and north draws the same three numbers from ``rng``, so the
    rest of the building does not depend on them.

    The heading of magnetic north in the building frame combines the building's orientation and the
    local declination (a few degrees), neither of which matters separately here.
    """
    (f_lo, f_hi), (i_lo, i_hi) = SITE_FIELDS[check_site(site)]
    magnitude = rng.uniform(f_lo, f_hi)
    inclination = np.deg2rad(rng.uniform(i_lo, i_hi))
    heading = rng.uniform(-np.pi, np.pi)  # drawn for every north, so that the stream stays the same
    if check_north(north) == "enu":
        heading = 0.5 * np.pi - building_yaw
    h = magnitude * np.cos(inclination)
    return np.array([h * np.cos(heading), h * np.sin(heading), -magnitude * np.sin(inclination)])


def corridor_graph(spec: BuildingSpec, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Nodes ``(M, 2)`` and edges ``(E, 2)`` of a connected grid of straight corridors."""
    nx, ny = spec.grid
    xs = np.concatenate([[0.0], np.cumsum(rng.uniform(0.6, 1.4, nx - 1))])
    ys = np.concatenate([[0.0], np.cumsum(rng.uniform(0.6, 1.4, ny - 1))])
    xs *= spec.size[0] / xs[-1]
    ys *= spec.size[1] / ys[-1]
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    nodes = np.stack([gx.ravel(), gy.ravel()], axis=1)
    idx = np.arange(nx * ny).reshape(nx, ny)
    edges = np.concatenate([
        np.stack([idx[:-1, :].ravel(), idx[1:, :].ravel()], axis=1),
        np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], axis=1),
    ])
    keep = np.ones(len(edges), dtype=bool)
    target = int(np.ceil(spec.keep * len(edges)))
    for e in rng.permutation(len(edges)):
        if keep.sum() <= target:
            break
        keep[e] = False
        if not _connected(len(nodes), edges[keep]):
            keep[e] = True
    return nodes, edges[keep]


def _connected(n_nodes: int, edges: np.ndarray) -> bool:
    adj = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n_nodes, n_nodes))
    return connected_components(adj, directed=False)[0] == 1


def steel_dipoles(spec: BuildingSpec, nodes: np.ndarray, edges: np.ndarray, b_earth: np.ndarray,
                  rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Positions ``(K, 3)`` (m) and moments ``(K, 3)`` (A·m²) of steel along walls and at hot spots.

    Moments are induced along the Earth field plus a random remanent part, with log-normal sizes.
    """
    positions, moments = [], []
    b_hat = b_earth / np.linalg.norm(b_earth)
    for a, b in edges:
        start, end = nodes[a], nodes[b]
        length = float(np.linalg.norm(end - start))
        direction = (end - start) / length
        normal = np.array([-direction[1], direction[0]])
        for side in (-1.0, 1.0):
            n = max(int(length / spec.dipole_spacing), 1)
            along = np.sort(rng.uniform(0.0, length, n))
            xy = start + along[:, None] * direction + side * (0.5 * spec.corridor_width + 0.2) * normal
            z = rng.uniform(-0.3, 3.2, n)
            positions.append(np.column_stack([xy, z]))
            moments.append(_moments(rng, n, spec.dipole_moment, b_hat))
    hot = rng.choice(len(nodes), size=min(spec.hot_spots, len(nodes)), replace=False)
    offsets = rng.uniform(-1.0, 1.0, (len(hot), 2)) * (0.5 * spec.corridor_width + 0.5)
    positions.append(np.column_stack([nodes[hot] + offsets, rng.uniform(-0.5, 0.0, len(hot))]))
    moments.append(_moments(rng, len(hot), spec.hot_spot_moment, b_hat))
    return np.concatenate(positions), np.concatenate(moments)


def _moments(rng: np.random.Generator, n: int, median: float, b_hat: np.ndarray) -> np.ndarray:
    remanent = rng.standard_normal((n, 3))
    remanent /= np.linalg.norm(remanent, axis=1, keepdims=True)
    direction = 0.6 * b_hat + remanent
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    return direction * (median * np.exp(0.6 * rng.standard_normal(n)))[:, None]


def dipole_field_on_grid(origin: np.ndarray, shape: tuple[int, int, int], step: np.ndarray,
                         positions: np.ndarray, moments: np.ndarray) -> np.ndarray:
    """Sum of tapered dipole fields (µT) on the grid ``origin + index · step``, shape ``(*shape, 3)``."""
    out = np.zeros((*shape, 3))
    reach = np.ceil(DIPOLE_CUTOFF / step[:2]).astype(int)
    z = origin[2] + step[2] * np.arange(shape[2])
    for pos, m in zip(positions, moments):
        centre = np.round((pos[:2] - origin[:2]) / step[:2]).astype(int)
        lo = np.maximum(centre - reach, 0)
        hi = np.minimum(centre + reach + 1, shape[:2])
        if np.any(hi <= lo):
            continue
        x = origin[0] + step[0] * np.arange(lo[0], hi[0])
        y = origin[1] + step[1] * np.arange(lo[1], hi[1])
        r = np.stack(np.meshgrid(x, y, z, indexing="ij"), axis=-1) - pos
        dist = np.maximum(np.linalg.norm(r, axis=-1, keepdims=True), 0.3)
        r_hat = r / dist
        b = MU0_OVER_4PI * (3.0 * r_hat * np.sum(r_hat * m, axis=-1, keepdims=True) - m) / dist**3
        taper = np.clip(1.0 - (dist / DIPOLE_CUTOFF) ** 2, 0.0, None) ** 2
        out[lo[0]:hi[0], lo[1]:hi[1]] += b * taper
    return out


def axial_susceptibility(length: float, width: float) -> float:
    """Effective susceptibility of a steel member magnetised along its axis (``length``, ``width`` in m).

    ``χ = 1 / (N + 1/(µr − 1))`` with the demagnetising factor of a slender prolate body,
    ``N ≈ (w/L)² (ln(2L/w) − 1)``: long bars reach the steel's own ``µr − 1``, stubby ones ``1/N``.
    """
    aspect = width / length
    demagnetising = aspect**2 * (np.log(2.0 / aspect) - 1.0)
    return 1.0 / (demagnetising + 1.0 / (STEEL_MU_R - 1.0))


def remanence_map(rng: np.random.Generator, shape: tuple[int, int], step: float, rms: float,
                  length: float) -> np.ndarray:
    """In-plane random moment per area (A), ``(nx, ny, 3)`` on cells of ``step`` m, z component 0.

    A Gaussian random field with covariance ``rms² exp(−r²/length²)`` per component, synthesised in
    the Fourier domain from white noise so that its spectrum (hence its far field) does not depend
    on ``step``, even where ``step`` does not resolve ``length``.
    """
    noise = rng.standard_normal((*shape, 2)) / step
    kx = 2.0 * np.pi * np.fft.fftfreq(shape[0], d=step)[:, None, None]
    ky = 2.0 * np.pi * np.fft.rfftfreq(shape[1], d=step)[None, :, None]
    transfer = rms * np.sqrt(np.pi) * length * np.exp(-(kx**2 + ky**2) * length**2 / 8.0)
    field = np.fft.irfft2(np.fft.rfft2(noise, axes=(0, 1)) * transfer, s=shape, axes=(0, 1))
    return np.concatenate([field, np.zeros((*shape, 1))], axis=-1)


def slab_magnetisation(b_earth: np.ndarray, shape: tuple[int, int], step: float,
                       rng: np.random.Generator) -> np.ndarray:
    """Moment per area (A) of one slab's rebar mesh on ``shape`` cells of ``step`` m.

    Each bar direction carries the Earth field's component along it, induced with the bars' own
    susceptibility ``µr − 1`` (a bar metres long has no demagnetisation), plus the calibrated remanence.
    """
    h = b_earth / (4.0 * np.pi * MU0_OVER_4PI)  # A/m
    induced = REBAR_STEEL * (STEEL_MU_R - 1.0) * np.array([h[0], h[1], 0.0])
    return induced + remanence_map(rng, shape, step, SLAB_REMANENCE, SLAB_REMANENCE_LENGTH)


@dataclass(frozen=True)
class Chain:
    """Collinear pieces ``vertices[i] → vertices[i+1]`` (m), each a magnetised rod or a current."""

    vertices: np.ndarray  # (K + 1, 3) m
    values: np.ndarray  # (K, 3) A·m moment per length of each rod, or (K,) A current of each segment


def structural_members(spec: StructuralSpec, nodes: np.ndarray, edges: np.ndarray, corridor_width: float,
                       b_earth: np.ndarray, rng: np.random.Generator) -> tuple[list[Chain], list[Chain]]:
    """The steel columns and beams (magnetised rods) and the DC conduits along the corridors, building frame.

    Columns stand in both walls at every crossing's corners and every ``column_spacing`` m between,
    continuous through ``STOREYS`` storeys (ours in the middle); beams run under the ceiling along
    both walls from column to column and across the corridor at every column pair. Each member
    carries the Earth field induced along its axis (``axial_susceptibility``) and across it (a thin
    rod's 2), plus a remanence along its axis drawn per storey or bay. A conduit is a closed
    rectangular loop under the ceiling along one corridor carrying a DC current.
    """
    h = b_earth / (4.0 * np.pi * MU0_OVER_4PI)  # A/m
    offset = 0.5 * corridor_width + 0.2
    beam_z = FLOOR_TO_CEILING - 0.2
    transverse = 1.0 / (0.5 + 1.0 / (STEEL_MU_R - 1.0))

    def rod_moments(axis: np.ndarray, length: float, area: float, n: int) -> np.ndarray:
        h_axial = float(h @ axis)
        induced = area * (axial_susceptibility(length, MEMBER_WIDTH) * h_axial * axis
                          + transverse * (h - h_axial * axis))
        return induced + area * MEMBER_REMANENCE * rng.standard_normal(n)[:, None] * axis

    z_storeys = FLOOR_TO_CEILING * (np.arange(STOREYS + 1) - STOREYS // 2)
    column_axis = np.array([0.0, 0.0, 1.0])

    def column(xy: np.ndarray) -> Chain:
        vertices = np.column_stack([np.tile(xy, (STOREYS + 1, 1)), z_storeys])
        return Chain(vertices, rod_moments(column_axis, z_storeys[-1] - z_storeys[0], spec.column_steel, STOREYS))

    corners = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]]) * offset
    rods = [column(node + c) for node in nodes for c in corners]
    conduits = []
    for a, b in edges:
        start, end = nodes[a], nodes[b]
        length = float(np.linalg.norm(end - start))
        direction = (end - start) / length
        normal = np.array([-direction[1], direction[0]])
        bays = max(int(round(length / spec.column_spacing)), 1)
        along = np.linspace(0.0, length, bays + 1)
        axis = np.array([*direction, 0.0])
        for side in (-1.0, 1.0):
            line = start + along[:, None] * direction + side * offset * normal
            rods.extend(column(xy) for xy in line[1:-1])
            rods.append(Chain(np.column_stack([line, np.full(bays + 1, beam_z)]),
                              rod_moments(axis, length, spec.beam_steel, bays)))
        cross_axis = np.array([*normal, 0.0])
        for s in along[1:-1]:
            ends = start + s * direction + np.outer([-offset, offset], normal)
            rods.append(Chain(np.column_stack([ends, np.full(2, beam_z)]),
                              rod_moments(cross_axis, 2.0 * offset, spec.beam_steel, 1)))
        if rng.random() < spec.conduit_share:
            loop = [start - offset * normal, end - offset * normal, end + offset * normal, start + offset * normal]
            loop = np.column_stack([np.array(loop + loop[:1]), np.full(5, FLOOR_TO_CEILING - 0.1)])
            current = spec.conduit_current * rng.uniform(0.2, 1.0) * rng.choice([-1.0, 1.0])
            conduits.append(Chain(loop, np.full(4, current)))
    return rods, conduits


def _chains_on_grid(origin: np.ndarray, shape: tuple[int, int, int], step: np.ndarray, chains: list[Chain],
                    field_of_chain, walkable: np.ndarray) -> np.ndarray:
    """Sum over ``chains`` of ``field_of_chain(points, vertices, values)`` (µT) on the grid, tapered to
    zero at ``LINE_CUTOFF`` m from each chain, at the grid columns where ``walkable (nx, ny)`` only."""
    out = np.zeros((*shape, 3))
    z = origin[2] + step[2] * np.arange(shape[2])
    for chain in chains:
        lo = np.floor((chain.vertices[:, :2].min(axis=0) - LINE_CUTOFF - origin[:2]) / step[:2])
        hi = np.ceil((chain.vertices[:, :2].max(axis=0) + LINE_CUTOFF - origin[:2]) / step[:2]) + 1
        lo, hi = np.maximum(lo, 0).astype(int), np.minimum(hi, shape[:2]).astype(int)
        if np.any(hi <= lo):
            continue
        x = origin[0] + step[0] * np.arange(lo[0], hi[0])
        y = origin[1] + step[1] * np.arange(lo[1], hi[1])
        points = np.stack(np.meshgrid(x, y, z, indexing="ij"), axis=-1).reshape(-1, 3)
        inside = np.flatnonzero(np.repeat(walkable[lo[0]:hi[0], lo[1]:hi[1]].ravel(), shape[2]))
        reach = _distance_to_polyline(points[inside], chain.vertices) / LINE_CUTOFF
        taper = np.clip(1.0 - reach**2, 0.0, None) ** 2
        near = inside[taper > 0.0]
        total = np.zeros_like(points)
        total[near] = field_of_chain(points[near], chain.vertices, chain.values) * taper[taper > 0.0, None]
        out[lo[0]:hi[0], lo[1]:hi[1]] += total.reshape(hi[0] - lo[0], hi[1] - lo[1], shape[2], 3)
    return out


def _distance_to_polyline(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Distance (m) from ``points (N, 3)`` to the polyline through ``vertices`` (collinear runs merged)."""
    d = np.diff(vertices, axis=0)
    turns = np.linalg.norm(np.cross(d[:-1], d[1:]), axis=1) > 1e-9
    corners = vertices[np.concatenate([[True], turns, [True]])]
    dist = np.full(len(points), np.inf)
    for a, b in zip(corners[:-1], corners[1:]):
        s = np.clip((points - a) @ (b - a) / float((b - a) @ (b - a)), 0.0, 1.0)
        delta = points - a - s[:, None] * (b - a)
        dist = np.minimum(dist, np.sqrt(np.einsum("nd,nd->n", delta, delta)))
    return dist


def _loop_field(points: np.ndarray, vertices: np.ndarray, currents: np.ndarray) -> np.ndarray:
    return sum(line_current_field(points, a, b, i) for a, b, i in zip(vertices[:-1], vertices[1:], currents))


def structural_field_on_grid(spec: StructuralSpec, nodes: np.ndarray, edges: np.ndarray, corridor_width: float,
                             b_earth: np.ndarray, origin: np.ndarray, shape: tuple[int, int, int], step: np.ndarray,
                             rng: np.random.Generator) -> np.ndarray:
    """Field (µT) of the slabs, columns, beams and conduits on the grid ``origin + index · step``.

    The slabs' field is computed everywhere, the members' and conduits' only at grid columns within
    ``WALK_BAND`` m of a corridor (walkers never leave the corridors; elsewhere the grid holds the
    Earth's, the hot spots' and the slabs' field only).
    """
    z = origin[2] + step[2] * np.arange(shape[2])
    overhang = int(np.ceil(SLAB_OVERHANG / step[0]))
    slab_shape = (shape[0] + 2 * overhang, shape[1] + 2 * overhang)
    out = np.zeros((*shape, 3))
    for z_slab in (-SLAB_COVER, FLOOR_TO_CEILING + SLAB_COVER):
        slab = sheet_field(slab_magnetisation(b_earth, slab_shape, step[0], rng), step[0], z - z_slab)
        out += slab[overhang:overhang + shape[0], overhang:overhang + shape[1]]
    rods, conduits = structural_members(spec, nodes, edges, corridor_width, b_earth, rng)
    walkable = np.zeros(shape[:2], dtype=bool)  # the corridors' bounding boxes widened by the band
    reach = 0.5 * corridor_width + WALK_BAND
    for a, b in edges:
        lo = np.maximum(np.floor((np.minimum(nodes[a], nodes[b]) - reach - origin[:2]) / step[:2]), 0).astype(int)
        hi = np.ceil((np.maximum(nodes[a], nodes[b]) + reach - origin[:2]) / step[:2]).astype(int) + 1
        walkable[lo[0]:hi[0], lo[1]:hi[1]] = True
    out += _chains_on_grid(origin, shape, step, rods, magnetised_chain_field, walkable)
    out += _chains_on_grid(origin, shape, step, conduits, _loop_field, walkable)
    return out


@functools.lru_cache(maxsize=8)
def make_building(number: int, seed: int = 0, field: str = "dipoles", site: str = "default",
                  north: str = "random") -> Building:
    """Building ``number`` (1, 2 or 3) of the dataset generated with ``seed`` (cached; do not mutate).

    ``field``: ``"dipoles"`` (the default: steel dipoles along the walls and hot spots) or
    ``"structural"`` (the hot spots, with the walls' steel as slabs, columns, beams and conduits;
    the same plan, Earth field and hot spots). ``site`` (:data:`SITE_FIELDS`): the range the Earth
    field is drawn from (the same plan; the steel is induced by that field). ``north``
    (:data:`NORTH_MODES`): where magnetic north lies (``enu``: along the world frame's +y).
    """
    if number not in BUILDING_SPECS:
        raise ValueError(f"unknown building {number!r}; the simulator has {sorted(BUILDING_SPECS)}")
    if field not in FIELD_MODELS:
        raise ValueError(f"unknown field model {field!r}; choose one of {list(FIELD_MODELS)}")
    spec = BUILDING_SPECS[number]
    rng = np.random.default_rng(np.random.SeedSequence([seed, 1, number]))
    b_earth = earth_field(rng, site, north, float(BUILDING_YAW[number]))
    nodes, edges = corridor_graph(spec, rng)
    positions, moments = steel_dipoles(spec, nodes, edges, b_earth, rng)
    if field == "structural":  # the structure replaces the wall dipoles; the hot spots stay
        n_hot = min(spec.hot_spots, len(nodes))
        positions, moments = positions[-n_hot:], moments[-n_hot:]
    margin = spec.corridor_width + 1.0
    lo = nodes.min(axis=0) - margin
    hi = nodes.max(axis=0) + margin
    step = np.array([GRID_STEP, GRID_STEP, GRID_Z[1] - GRID_Z[0]])
    origin = np.array([lo[0], lo[1], GRID_Z[0]])
    shape = (int(np.ceil((hi[0] - lo[0]) / GRID_STEP)) + 1, int(np.ceil((hi[1] - lo[1]) / GRID_STEP)) + 1, len(GRID_Z))
    grid = dipole_field_on_grid(origin, shape, step, positions, moments) + b_earth
    if field == "structural":
        structural_rng = np.random.default_rng(np.random.SeedSequence([seed, 6, number]))
        grid += structural_field_on_grid(STRUCTURAL_SPECS[number], nodes, edges, spec.corridor_width, b_earth,
                                         origin, shape, step, structural_rng)
    return Building(number=number, nodes=nodes, edges=edges, corridor_width=spec.corridor_width,
                    turn_sigma=spec.turn_sigma, earth_field=b_earth, grid_origin=origin, grid_step=step,
                    field_grid=grid, field_model=field)


def heading_error(field: np.ndarray, earth: np.ndarray) -> np.ndarray:
    """Signed angle (rad) from the Earth field's horizontal direction to that of ``field (..., 3)``."""
    a = np.arctan2(field[..., 1], field[..., 0]) - np.arctan2(earth[1], earth[0])
    return (a + np.pi) % (2.0 * np.pi) - np.pi
