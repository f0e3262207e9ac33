"""Procedural multi-room homes, deterministic per seed.

The footprint is cut by binary space partitioning into rooms (and sometimes a corridor); every
cut carries at least one door, so the home is connected by construction, and more doors or wide
openings appear at random. Walls lie between the rows of the 1 m navigation grid (jittered a
little), doors are centred close to a grid line so the graph passes through them on both the
1.0 m and the 0.5 m grid. Rooms get a type from their size and furniture of that type: beds,
sofas, tables with legs (free space underneath), shelves, counters; clutter below the obstacle
band (rugs, toys), fixtures above it (wall cabinets, hanging lamps).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avgen_sim.navgraph import NavGraph
from avgen_sim.scene import CLUTTER, FIXTURE, FURNITURE, WALL, Door, Room, Scene

GENERATOR = "home-v1"


@dataclass(frozen=True)
class HomeConfig:
    """Sizes are in metres; footprint sides in whole grid cells (1 m)."""

    width_cells: tuple[int, int] = (9, 17)
    depth_cells: tuple[int, int] = (8, 15)
    min_room_cells: int = 2
    room_area: tuple[float, float] = (12.0, 30.0)
    corridor_prob: float = 0.35
    ceiling_height: tuple[float, float] = (2.4, 3.0)
    wall_thickness: float = 0.1
    wall_jitter: float = 0.15
    door_width: tuple[float, float] = (0.8, 1.05)
    open_plan_prob: float = 0.12
    extra_door_prob: float = 0.3
    furniture_coverage: float = 0.38


# -- BSP layout -------------------------------------------------------------------------------
def _wall_line(cell_edge: int, rng: np.random.Generator, jitter: float) -> float:
    """Metres of the wall between cells ``cell_edge - 1`` and ``cell_edge``."""
    return cell_edge - 0.5 + float(rng.uniform(-jitter, jitter))


def _layout(w: int, d: int, cfg: HomeConfig, rng: np.random.Generator):
    """Leaf rooms (cell rectangles), cuts, and the wall coordinates of every cell edge used."""
    xs: dict[int, float] = {0: -0.5, w: w - 0.5}
    ys: dict[int, float] = {0: -0.5, d: d - 0.5}
    leaves: list[tuple[int, int, int, int, bool]] = []
    cuts: list[tuple[int, int, int, int]] = []  # axis, cell edge, lo cell, hi cell
    stack = [(0, 0, w, d, False)]
    m = cfg.min_room_cells
    while stack:
        x0, y0, x1, y1, is_corr = stack.pop()
        cw, ch = x1 - x0, y1 - y0
        target = rng.uniform(*cfg.room_area)
        can_x, can_y = cw >= 2 * m, ch >= 2 * m
        if is_corr or (cw * ch <= target and max(cw, ch) <= 7) or not (can_x or can_y):
            leaves.append((x0, y0, x1, y1, is_corr))
            continue
        axis = 0 if (cw > ch or (cw == ch and rng.random() < 0.5)) and can_x else (1 if can_y else 0)
        span, start = (cw, x0) if axis == 0 else (ch, y0)
        other = ch if axis == 0 else cw
        # A corridor strip across the long side of a big region.
        if span >= 2 * m + 1 and other >= 5 and span >= 7 and rng.random() < cfg.corridor_prob:
            cwid = 1 if rng.random() < 0.6 else 2
            k = int(rng.integers(start + m, start + span - m - cwid + 1))
            if axis == 0:
                parts = [(x0, y0, k, y1, False), (k, y0, k + cwid, y1, True), (k + cwid, y0, x1, y1, False)]
                cuts += [(0, k, y0, y1), (0, k + cwid, y0, y1)]
            else:
                parts = [(x0, y0, x1, k, False), (x0, k, x1, k + cwid, True), (x0, k + cwid, x1, y1, False)]
                cuts += [(1, k, x0, x1), (1, k + cwid, x0, x1)]
            stack.extend(parts)
            continue
        frac = rng.uniform(0.35, 0.65)
        k = int(np.clip(round(start + frac * span), start + m, start + span - m))
        if axis == 0:
            stack += [(x0, y0, k, y1, False), (k, y0, x1, y1, False)]
        else:
            stack += [(x0, y0, x1, k, False), (x0, k, x1, y1, False)]
        cuts.append((axis, k, y0 if axis == 0 else x0, y1 if axis == 0 else x1))
    for axis, k, _, _ in cuts:
        table = xs if axis == 0 else ys
        if k not in table:
            table[k] = _wall_line(k, rng, cfg.wall_jitter)
    return leaves, cuts, xs, ys


def _door_in(lo: float, hi: float, rng: np.random.Generator, cfg: HomeConfig, wide: bool):
    """A door interval inside the wall interval [lo, hi] that a grid line passes through with room
    to spare for the agent, or None. Grid lines (cell centres) are the integers."""
    margin = 0.5 * cfg.wall_thickness + 0.02
    lo, hi = lo + margin, hi - margin
    if wide and hi - lo > 1.6:
        width = float(rng.uniform(1.4, min(2.4, hi - lo)))
        start = float(rng.uniform(lo, hi - width))
        return start, start + width
    w_lo, w_hi = cfg.door_width
    for _ in range(4):
        width = float(rng.uniform(w_lo, w_hi))
        clearance = 0.2  # from the grid line to the jambs: agent radius + margin
        options = []
        for t in range(int(np.ceil(lo)), int(np.floor(hi)) + 1):
            # door centre c: c - width/2 >= lo, c + width/2 <= hi, |c - t| <= width/2 - clearance
            c_lo = max(lo + width / 2, t - (width / 2 - clearance))
            c_hi = min(hi - width / 2, t + (width / 2 - clearance))
            if c_lo <= c_hi:
                options.append((c_lo, c_hi))
        if options:
            c_lo, c_hi = options[int(rng.integers(len(options)))]
            c = float(rng.uniform(c_lo, c_hi))
            return c - width / 2, c + width / 2
        w_lo, w_hi = 0.7, max(0.7, width - 0.1)  # narrower doors fit more walls
    return None


# -- furniture --------------------------------------------------------------------------------
# Each part: (u0, v0, u1, v1, z0, z1) in an item frame where u runs along the wall and v away
# from it, both in [0, 1] of the item's length L and depth D; z in metres.
Part = tuple[float, float, float, float, float, float]


def _table_parts(top: float, thickness: float = 0.04, leg: float = 0.06) -> list[Part]:
    lu, lv = leg, leg
    legs = [(0, 0, lu, lv), (1 - lu, 0, 1, lv), (0, 1 - lv, lu, 1), (1 - lu, 1 - lv, 1, 1)]
    return [(0, 0, 1, 1, top - thickness, top)] + [(a, b, c, e, 0.0, top - thickness) for a, b, c, e in legs]


def _catalogue(rng: np.random.Generator, ceiling: float) -> dict[str, tuple]:
    """name -> (length range, depth range, parts, kind, placement). Parts may depend on rng."""
    u = rng.uniform
    return {
        "bed": ((1.4, 1.8), (1.9, 2.1), [(0, 0.04, 1, 1, 0, 0.5), (0, 0, 1, 0.04, 0, 1.0)], FURNITURE, "wall"),
        "nightstand": ((0.4, 0.5), (0.35, 0.45), [(0, 0, 1, 1, 0, 0.55)], FURNITURE, "wall"),
        "wardrobe": ((1.0, 1.8), (0.55, 0.62), [(0, 0, 1, 1, 0, 2.0)], FURNITURE, "wall"),
        "sofa": (
            (1.8, 2.4),
            (0.85, 0.95),
            [(0, 0, 1, 1, 0, 0.45), (0, 0, 1, 0.22, 0, 0.85), (0, 0, 0.08, 1, 0, 0.62), (0.92, 0, 1, 1, 0, 0.62)],
            FURNITURE,
            "wall",
        ),
        "coffee_table": ((0.9, 1.2), (0.5, 0.7), _table_parts(0.45), FURNITURE, "centre"),
        "dining_table": ((1.2, 1.8), (0.8, 1.0), _table_parts(0.75), FURNITURE, "centre"),
        "desk": ((1.0, 1.4), (0.55, 0.7), _table_parts(0.74), FURNITURE, "wall"),
        "chair": (
            (0.42, 0.48),
            (0.42, 0.48),
            [*_table_parts(0.46, 0.05, 0.08), (0, 0, 1, 0.1, 0.46, 0.9)],
            FURNITURE,
            "centre",
        ),
        "bookshelf": ((0.8, 1.2), (0.3, 0.38), [(0, 0, 1, 1, 0, float(u(1.8, 2.1)))], FURNITURE, "wall"),
        "tv_stand": ((1.2, 1.6), (0.38, 0.45), [(0, 0, 1, 1, 0, 0.5)], FURNITURE, "wall"),
        "counter": ((1.6, 3.0), (0.6, 0.62), [(0, 0, 1, 1, 0, 0.9)], FURNITURE, "wall"),
        "fridge": ((0.65, 0.75), (0.65, 0.72), [(0, 0, 1, 1, 0, 1.8)], FURNITURE, "wall"),
        "bathtub": ((1.5, 1.7), (0.7, 0.8), [(0, 0, 1, 1, 0, 0.55)], FURNITURE, "wall"),
        "toilet": ((0.38, 0.42), (0.6, 0.7), [(0, 0, 1, 0.3, 0, 0.8), (0.1, 0.3, 0.9, 1, 0, 0.42)], FURNITURE, "wall"),
        "sink": ((0.55, 0.8), (0.42, 0.5), [(0, 0, 1, 1, 0, 0.85)], FURNITURE, "wall"),
        "plant": (
            (0.35, 0.45),
            (0.35, 0.45),
            [(0.2, 0.2, 0.8, 0.8, 0, 0.35), (0, 0, 1, 1, 0.35, float(u(1.0, 1.4)))],
            FURNITURE,
            "wall",
        ),
        "console": ((0.9, 1.2), (0.3, 0.35), [(0, 0, 1, 1, 0, 0.8)], FURNITURE, "wall"),
        # below the obstacle band (the agent drives over them; depth sees them)
        "rug": ((1.4, 2.4), (1.0, 1.7), [(0, 0, 1, 1, 0, 0.015)], CLUTTER, "centre"),
        "toy_box": ((0.25, 0.45), (0.2, 0.4), [(0, 0, 1, 1, 0, float(u(0.06, 0.15)))], CLUTTER, "centre"),
        "cushion": ((0.4, 0.6), (0.4, 0.6), [(0, 0, 1, 1, 0, 0.12)], CLUTTER, "centre"),
        # above the obstacle band
        "wall_cabinet": ((0.8, 1.8), (0.32, 0.36), [(0, 0, 1, 1, 1.58, min(2.2, ceiling - 0.05))], FIXTURE, "wall"),
        "hanging_lamp": ((0.3, 0.5), (0.3, 0.5), [(0, 0, 1, 1, ceiling - 0.75, ceiling - 0.45)], FIXTURE, "centre"),
        "wall_shelf": ((0.6, 1.0), (0.2, 0.26), [(0, 0, 1, 1, 1.62, 1.68)], FIXTURE, "wall"),
    }


ROOM_FURNITURE = {
    "bedroom": ["bed", "nightstand", "wardrobe", "desk", "chair", "rug", "cushion", "wall_shelf", "plant"],
    "living_room": [
        "sofa",
        "tv_stand",
        "coffee_table",
        "bookshelf",
        "plant",
        "rug",
        "hanging_lamp",
        "toy_box",
        "console",
    ],
    "kitchen": ["counter", "fridge", "wall_cabinet", "dining_table", "chair", "chair", "hanging_lamp"],
    "dining_room": ["dining_table", "chair", "chair", "chair", "console", "hanging_lamp", "plant", "rug"],
    "bathroom": ["bathtub", "toilet", "sink", "wall_cabinet"],
    "office": ["desk", "chair", "bookshelf", "bookshelf", "plant", "toy_box", "wall_shelf"],
    "corridor": ["wall_shelf", "hanging_lamp"],
}


def _room_types(rooms: list[tuple[float, float, float, float, bool]], rng: np.random.Generator) -> list[str]:
    """Largest room the living room, then a kitchen, the smallest ones bathrooms (one per four
    rooms), the rest bedrooms with an office or dining room now and then."""
    area = [(x1 - x0) * (y1 - y0) for x0, y0, x1, y1, _ in rooms]
    plain = sorted((i for i, r in enumerate(rooms) if not r[4]), key=lambda i: -area[i])
    types = ["corridor" if r[4] else "" for r in rooms]
    n_bath = max(1, len(plain) // 4)
    for rank, i in enumerate(plain):
        if rank == 0:
            types[i] = "living_room"
        elif rank == 1:
            types[i] = "kitchen"
        elif rank >= len(plain) - n_bath:
            types[i] = "bathroom"
        else:
            types[i] = str(rng.choice(["bedroom", "bedroom", "bedroom", "office", "dining_room"]))
    return types


def _place(
    local: Part, side: int, room: tuple[float, float, float, float], at: float, L: float, D: float, offset: float = 0.0
) -> tuple[float, float, float, float, float, float]:
    """World box of a part of an item against side ``side`` (0 S, 1 E, 2 N, 3 W) of ``room``;
    ``at`` is the item's start along the wall, ``offset`` its distance from the wall."""
    x0, y0, x1, y1 = room
    u0, v0, u1, v1, z0, z1 = local
    a0, a1, b0, b1 = at + u0 * L, at + u1 * L, offset + v0 * D, offset + v1 * D
    if side == 0:
        return (a0, y0 + b0, a1, y0 + b1, z0, z1)
    if side == 2:
        return (x1 - (a1 - x0), y1 - b1, x1 - (a0 - x0), y1 - b0, z0, z1)
    if side == 1:
        return (x1 - b1, a0, x1 - b0, a1, z0, z1)
    return (x0 + b0, y1 - (a1 - y0), x0 + b1, y1 - (a0 - y0), z0, z1)


def _overlaps(a, b, gap: float) -> bool:
    return a[0] < b[2] + gap and b[0] < a[2] + gap and a[1] < b[3] + gap and b[1] < a[3] + gap


def _furnish(
    room: Room, keep_out: list[tuple], ceiling: float, rng: np.random.Generator, cfg: HomeConfig
) -> list[tuple[tuple, int, str]]:
    """Boxes ``(box, kind, label)`` of the furniture of one room."""
    rect = (room.x0, room.y0, room.x1, room.y1)
    cat = _catalogue(rng, ceiling)
    placed: list[list[tuple[tuple, int, str]]] = []
    footprints: list[tuple] = []  # blocking footprints only (clutter and fixtures may overlap)
    blocked_area = 0.0
    names = list(ROOM_FURNITURE[room.kind])
    rng.shuffle(names)
    for name in names:
        (l_rng, d_rng, parts, kind, where) = cat[name]
        L, D = float(rng.uniform(*l_rng)), float(rng.uniform(*d_rng))
        for _ in range(12):
            if where == "wall":
                side = int(rng.integers(4))
                along = (room.x1 - room.x0) if side in (0, 2) else (room.y1 - room.y0)
                if along < L + 0.1:
                    continue
                start = (room.x0 if side in (0, 2) else room.y0) + float(rng.uniform(0.05, along - L - 0.05))
                boxes = [_place(p, side, rect, start, L, D, 0.03) for p in parts]
            else:
                w, h = (L, D) if rng.random() < 0.5 else (D, L)
                if room.x1 - room.x0 < w + 1.2 or room.y1 - room.y0 < h + 1.2:
                    continue
                cx = float(rng.uniform(room.x0 + 0.6 + w / 2, room.x1 - 0.6 - w / 2))
                cy = float(rng.uniform(room.y0 + 0.6 + h / 2, room.y1 - 0.6 - h / 2))
                sub = (cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2)
                boxes = (
                    [_place(p, 0, sub, sub[0], w, h, 0.0) for p in parts]
                    if (w, h) == (L, D)
                    else [_place(p, 1, sub, sub[1], h, w, 0.0) for p in parts]
                )
            fp = (
                min(b[0] for b in boxes),
                min(b[1] for b in boxes),
                max(b[2] for b in boxes),
                max(b[3] for b in boxes),
            )
            if fp[0] < room.x0 or fp[1] < room.y0 or fp[2] > room.x1 or fp[3] > room.y1:
                continue
            if kind == FURNITURE:
                if any(_overlaps(fp, k, 0.0) for k in keep_out) or any(_overlaps(fp, f, 0.08) for f in footprints):
                    continue
                area = (fp[2] - fp[0]) * (fp[3] - fp[1])
                if blocked_area + area > cfg.furniture_coverage * room.area:
                    break
                blocked_area += area
                footprints.append(fp)
            elif kind == FIXTURE and where == "wall" and any(_overlaps(fp, k, 0.0) for k in keep_out):
                continue
            placed.append([(b, kind, name) for b in boxes])
            break
    return placed


# -- the home ---------------------------------------------------------------------------------
def generate_home(seed: int, cfg: HomeConfig | None = None, scene_id: str | None = None) -> Scene:
    """A furnished multi-room home; the same seed always gives the same scene."""
    cfg = cfg or HomeConfig()
    rng = np.random.default_rng([seed, 0xA06E])
    w = int(rng.integers(cfg.width_cells[0], cfg.width_cells[1] + 1))
    d = int(rng.integers(cfg.depth_cells[0], cfg.depth_cells[1] + 1))
    ceiling = round(float(rng.uniform(*cfg.ceiling_height)), 2)
    leaves, cuts, xs, ys = _layout(w, d, cfg, rng)
    t2 = cfg.wall_thickness / 2

    rects = [(xs[x0] + t2, ys[y0] + t2, xs[x1] - t2, ys[y1] - t2, corr) for x0, y0, x1, y1, corr in leaves]
    types = _room_types(rects, rng)
    counts: dict[str, int] = {}
    rooms = []
    for (x0, y0, x1, y1, _), kind in zip(rects, types, strict=True):
        counts[kind] = counts.get(kind, 0) + 1
        rooms.append(Room(f"{kind}_{counts[kind]}", kind, x0, y0, x1, y1))
    cell_of = {(a, b, c, e): i for i, (a, b, c, e, _) in enumerate(leaves)}

    boxes: list[tuple] = []
    kinds: list[int] = []
    labels: list[str] = []
    doors: list[Door] = []

    def add_wall(axis: int, pos: float, lo: float, hi: float) -> None:
        if hi - lo <= 1e-6:
            return
        box = (pos - t2, lo, pos + t2, hi, 0.0, ceiling) if axis == 0 else (lo, pos - t2, hi, pos + t2, 0.0, ceiling)
        boxes.append(box)
        kinds.append(WALL)
        labels.append("wall")

    # Exterior walls.
    X0, X1, Y0, Y1 = xs[0], xs[w], ys[0], ys[d]
    add_wall(1, Y0, X0 - t2, X1 + t2)
    add_wall(1, Y1, X0 - t2, X1 + t2)
    add_wall(0, X0, Y0 + t2, Y1 - t2)
    add_wall(0, X1, Y0 + t2, Y1 - t2)

    # Interior walls with doors: find the leaf rooms facing each other across every cut.
    for axis, k, lo_cell, hi_cell in cuts:
        pos = (xs if axis == 0 else ys)[k]
        coords = ys if axis == 0 else xs
        # Leaves on the low side end at k, leaves on the high side start at k; their extents
        # along the wall overlap in the door candidates.
        along = (1, 3) if axis == 0 else (0, 2)
        low = [(r[along[0]], r[along[1]], i) for r, i in cell_of.items() if r[axis + 2] == k]
        high = [(r[along[0]], r[along[1]], j) for r, j in cell_of.items() if r[axis] == k]
        facing = []
        for a0, a1, i in low:
            for b0, b1, j in high:
                lo, hi = max(a0, b0, lo_cell), min(a1, b1, hi_cell)
                if hi > lo:
                    facing.append((lo, hi, i, j))
        facing.sort()
        gaps = []
        # One door is required on every cut (the home stays connected): try the facing pairs in
        # random order until one takes a door. Other pairs get one with some probability.
        order = [int(n) for n in rng.permutation(len(facing))]
        has_door = False
        for n in order:
            lo, hi, i, j = facing[n]
            corridor = types[i] == "corridor" or types[j] == "corridor"
            p_extra = 0.85 if corridor else cfg.extra_door_prob
            if has_door and rng.random() >= p_extra:
                continue
            wide = not corridor and rng.random() < cfg.open_plan_prob
            gap = _door_in(coords[lo], coords[hi], rng, cfg, wide)
            if gap is None:
                continue
            has_door = True
            gaps.append(gap)
            if axis == 0:
                doors.append(Door(pos - t2, gap[0], pos + t2, gap[1], (rooms[i].name, rooms[j].name)))
            else:
                doors.append(Door(gap[0], pos - t2, gap[1], pos + t2, (rooms[i].name, rooms[j].name)))
        start = coords[lo_cell] + (t2 if lo_cell == 0 else -t2)
        end = coords[hi_cell] - (t2 if hi_cell == (d if axis == 0 else w) else -t2)
        for g0, g1 in sorted(gaps):
            add_wall(axis, pos, start, g0)
            start = g1
        add_wall(axis, pos, start, end)

    # Furniture, keeping door zones clear on both sides.
    keep_out = []
    for door in doors:
        x0, y0, x1, y1 = door.x0, door.y0, door.x1, door.y1
        if x1 - x0 < y1 - y0:  # wall along y: door opens in x
            keep_out.append((x0 - 1.0, y0 - 0.1, x1 + 1.0, y1 + 0.1))
        else:
            keep_out.append((x0 - 0.1, y0 - 1.0, x1 + 0.1, y1 + 1.0))
    item_of = [-1] * len(boxes)  # walls belong to no furniture item
    n_items = 0
    for room in rooms:
        for item in _furnish(room, keep_out, ceiling, rng, cfg):
            for box, kind, label in item:
                boxes.append(tuple(round(v, 4) for v in box))
                kinds.append(kind)
                labels.append(label)
                item_of.append(n_items)
            n_items += 1

    def build(keep: np.ndarray) -> Scene:
        return Scene(
            scene_id=scene_id or f"{GENERATOR}-{seed:05d}",
            bounds=(X0 - t2, Y0 - t2, X1 + t2, Y1 + t2),
            ceiling_height=ceiling,
            boxes=np.array(boxes, dtype=np.float64)[keep],
            kinds=np.array(kinds, dtype=np.int8)[keep],
            labels=[lab for lab, k in zip(labels, keep, strict=True) if k],
            rooms=rooms,
            doors=doors,
            source={"generator": GENERATOR, "seed": int(seed)},
        )

    # Furniture must not cut the home apart: while free grid nodes are disconnected from the
    # rest, remove the blocking item closest to them.
    keep = np.ones(len(boxes), dtype=bool)
    items = np.array(item_of)
    arr = np.array(boxes, dtype=np.float64)
    blocking_item = (np.array(kinds) == FURNITURE) & (items >= 0)
    scene = build(keep)
    for _ in range(40):
        graph = NavGraph(scene)
        if graph.dropped_nodes == 0:
            break
        candidates = np.nonzero(blocking_item & keep)[0]
        if len(candidates) == 0:
            break
        cx = np.clip(graph.dropped_positions[:, None, 0], arr[candidates, 0], arr[candidates, 2])
        cy = np.clip(graph.dropped_positions[:, None, 1], arr[candidates, 1], arr[candidates, 3])
        dist = np.hypot(cx - graph.dropped_positions[:, None, 0], cy - graph.dropped_positions[:, None, 1]).min(axis=0)
        victim = items[candidates[int(np.argmin(dist))]]
        keep &= items != victim
        scene = build(keep)
    return scene
