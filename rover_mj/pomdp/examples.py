"""Benchmark POMDPs built in code by their rules: Tiger, RockSample(n, k), Hallway-like
navigation models (of Hallway's and Hallway2's sizes), and a Tag model of TagAvoid's size."""

from __future__ import annotations

import numpy as np

from .model import POMDP, SparseTransitions

__all__ = ["HALLWAY2_MAP", "HALLWAY_MAP", "STANDARD_LAYOUTS", "STANDARD_SUITE", "TAG_MAP",
           "benchmark", "hallway", "rock_sample", "tag_avoid", "tiger"]


def tiger(discount: float = 0.95) -> POMDP:
    """Returns the Tiger problem (Kaelbling, Littman and Cassandra 1998).

    Listening costs 1 and hears the tiger's side right 85 % of the time; opening the
    tiger's door costs 100, the other door pays 10; opening restarts with the tiger
    placed at random. The optimal value at the uniform belief is 19.37 for discount 0.95.
    """
    half = np.full((2, 2), 0.5)
    T = np.stack([np.eye(2), half, half])
    Z = np.stack([np.array([[0.85, 0.15], [0.15, 0.85]]), half, half])
    R = np.array([[-1.0, -1.0], [-100.0, 10.0], [10.0, -100.0]])
    return POMDP(("tiger-left", "tiger-right"), ("listen", "open-left", "open-right"),
                 ("tiger-left", "tiger-right"), T, Z, R, discount, np.array([0.5, 0.5]))


#: The rock layouts of the published RockSample(n, k) instances (Smith and Simmons 2004;
#: the same layouts as APPL's and DESPOT's files): grid size and rock count -> the rover's
#: start and the rocks, as (x, y) with x growing east, towards the exit.
STANDARD_LAYOUTS: dict[tuple[int, int], tuple[tuple[int, int], tuple[tuple[int, int], ...]]] = {
    (4, 4): ((0, 2), ((3, 1), (2, 1), (1, 3), (1, 0))),
    (5, 5): ((0, 2), ((2, 4), (0, 4), (3, 3), (2, 2), (4, 1))),
    (5, 7): ((0, 2), ((1, 0), (2, 1), (1, 2), (2, 2), (4, 2), (0, 3), (3, 4))),
    (7, 8): ((0, 3), ((2, 0), (0, 1), (3, 1), (6, 3), (2, 4), (3, 4), (5, 5), (1, 6))),
    (11, 11): ((0, 5), ((0, 3), (0, 7), (1, 8), (2, 4), (3, 3), (3, 8), (4, 3), (5, 8),
                        (6, 1), (9, 3), (9, 9))),
}
#: Reward of an illegal action: a move into the north, south or west edge, or ``sample``
#: where there is no rock (the rover stays where it is).
ILLEGAL_REWARD = -100.0
#: Above this many states ``rock_sample(sparse=None)`` stores T as CSR.
SPARSE_ABOVE = 1000


def rock_sample(n: int = 4, k: int | None = None, *,
                rocks: tuple[tuple[int, int], ...] | None = None,
                start: tuple[int, int] | None = None, half_distance: float = 20.0,
                discount: float = 0.95, sparse: bool | None = None) -> POMDP:
    """Returns RockSample(n, k) (Smith and Simmons 2004) on an n x n grid.

    The rover starts at ``start`` knowing where the k rocks are but not which are good
    (each good with probability 1/2, independently). ``rocks`` and ``start`` default to
    the published layout of RockSample(n, k) (:data:`STANDARD_LAYOUTS`); ``k`` defaults
    to 4 on the 4 x 4 grid. Actions: ``north``, ``south``, ``east``, ``west``,
    ``sample``, ``check-0`` .. ``check-{k-1}``. Moves are deterministic; moving east off
    the grid pays +10 and ends the run (the terminal state ``exit`` loops with reward 0);
    a move into another edge stays put and pays -100, as does ``sample`` off a rock.
    ``sample`` on a rock pays +10 if it is good (it then turns bad) and -10 if it is bad.
    ``check-i`` reports rock i as it is with probability (1 + 2**(-d / half_distance)) / 2
    at Euclidean distance d (exactly at d = 0). Two observations, ``good`` and ``bad``;
    every action but a check reports ``bad``, which then carries no information.
    ``n * n * 2**k + 1`` states; ``sparse`` stores T as CSR (default: above
    :data:`SPARSE_ABOVE` states).
    """
    if rocks is None:
        key = (n, 4 if k is None and n == 4 else k)
        if key not in STANDARD_LAYOUTS:
            raise ValueError(f"no published layout for RockSample{key}; pass rocks= "
                             f"(published: {sorted(STANDARD_LAYOUTS)})")
        default_start, rocks = STANDARD_LAYOUTS[key]
        start = default_start if start is None else start
    rocks = tuple((int(x), int(y)) for x, y in rocks)
    k = len(rocks)
    if n < 2 or k < 1:
        raise ValueError(f"n must be >= 2 and rocks non-empty, got n={n}, {k} rocks")
    if len(set(rocks)) != k:
        raise ValueError(f"rocks must lie on distinct cells, got {rocks}")
    start = (0, n // 2) if start is None else (int(start[0]), int(start[1]))
    for x, y in rocks + (start,):
        if not (0 <= x < n and 0 <= y < n):
            raise ValueError(f"cell {(x, y)} lies outside the {n} x {n} grid")
    if not half_distance > 0:
        raise ValueError(f"half_distance must be > 0, got {half_distance!r}")
    C = 2 ** k  # rock configurations; bit i set = rock i good
    S = n * n * C + 1
    exit_state = S - 1
    cell = np.arange(n * n * C) // C  # cell = x * n + y
    config = np.arange(n * n * C) % C
    xs, ys = cell // n, cell % n
    s_all = np.arange(n * n * C)

    def at(x, y, c):
        return (x * n + y) * C + c

    actions = ("north", "south", "east", "west", "sample") + tuple(
        f"check-{i}" for i in range(k))
    A = len(actions)
    nxt = np.empty((A, S), dtype=np.int64)
    R = np.zeros((A, S))
    for a, (dx, dy) in enumerate(((0, 1), (0, -1), (1, 0), (-1, 0))):
        x2, y2 = xs + dx, ys + dy
        inside = (x2 >= 0) & (x2 < n) & (y2 >= 0) & (y2 < n)
        nxt[a, :-1] = np.where(inside, at(x2, y2, config), s_all)
        R[a, :-1] = np.where(inside, 0.0, ILLEGAL_REWARD)
        if dx == 1:  # east off the grid: the exit
            nxt[a, :-1][~inside] = exit_state
            R[a, :-1][~inside] = 10.0
    rock_at = np.full(n * n, -1)
    for i, (x, y) in enumerate(rocks):
        rock_at[x * n + y] = i
    here = rock_at[cell]
    on_rock = here >= 0
    good = on_rock & ((config >> np.maximum(here, 0)) & 1).astype(bool)
    nxt[4, :-1] = np.where(good, s_all - (1 << np.maximum(here, 0)), s_all)
    R[4, :-1] = np.where(good, 10.0, np.where(on_rock, -10.0, ILLEGAL_REWARD))
    nxt[5:, :-1] = s_all
    nxt[:, exit_state] = exit_state
    R[:, exit_state] = 0.0
    # A check's observation depends on the state it leaves unchanged (s' = s).
    Z = np.zeros((A, S, 2))
    Z[:, :, 1] = 1.0
    for i, (rx, ry) in enumerate(rocks):
        eff = 0.5 * (1.0 + 2.0 ** (-np.hypot(rx - xs, ry - ys) / half_distance))
        is_good = ((config >> i) & 1).astype(bool)
        Z[5 + i, :-1, 0] = np.where(is_good, eff, 1.0 - eff)
        Z[5 + i, :-1, 1] = 1.0 - Z[5 + i, :-1, 0]
    if sparse is None:
        sparse = S > SPARSE_ABOVE
    if sparse:
        indptr = np.arange(S + 1)
        T = SparseTransitions(S, [(indptr, nxt[a], np.ones(S)) for a in range(A)])
    else:
        T = np.zeros((A, S, S))
        T[np.arange(A)[:, None], np.arange(S)[None, :], nxt] = 1.0
    b0 = np.zeros(S)
    b0[at(start[0], start[1], np.arange(C))] = 1.0 / C
    states = tuple(f"x{x}y{y}r{c:0{k}b}" for x in range(n) for y in range(n)
                   for c in range(C))
    return POMDP(states + ("exit",), actions, ("good", "bad"), T, Z, R, discount, b0)


#: The default map of :func:`hallway`: 15 free cells, so 60 states as in Littman,
#: Cassandra and Kaelbling's Hallway (1995). ``#`` wall, ``.`` free, ``G`` the goal.
HALLWAY_MAP = (
    "#############",
    "#...........#",
    "#.###.#.###G#",
    "#############",
)
#: A map of 23 free cells for :func:`hallway`: 92 states, the size of Littman, Cassandra
#: and Kaelbling's Hallway2 (a map of our own: three corridors joined by four passages).
HALLWAY2_MAP = (
    "###########",
    "#.........#",
    "#.#.###.#.#",
    "#.........#",
    "#####G#####",
)
HEADINGS = ("north", "east", "south", "west")
_STEP = ((0, -1), (1, 0), (0, 1), (-1, 0))  # (dx, dy) per heading, y growing down the map


def hallway(layout: tuple[str, ...] = HALLWAY_MAP, *, forward_success: float = 0.8,
            turn_success: float = 0.9, sensor_error: float = 0.05,
            discount: float = 0.95) -> POMDP:
    """Returns a Hallway-like navigation POMDP on a grid map (after Littman, Cassandra
    and Kaelbling 1995).

    A state is a free cell and a heading. Actions: ``stay``, ``forward`` (moves one cell
    with probability ``forward_success`` unless a wall is ahead, else stays),
    ``turn-left``, ``turn-right``, ``turn-around`` (each turns with probability
    ``turn_success``, else nothing changes). Entering the goal cell pays 1; there the
    robot sees ``goal``, and its next action puts it in a state drawn uniformly from the
    non-goal states, which is also the start belief. Elsewhere it senses the walls in
    front, to the left, behind and to the right, as four bits each read wrong with
    probability ``sensor_error`` (16 observations; 17 with ``goal``).
    """
    rows = tuple(layout)
    if not rows or len({len(r) for r in rows}) != 1 or set("".join(rows)) - set("#.G"):
        raise ValueError("layout must be equal-length rows of '#', '.' and 'G'")
    if "".join(rows).count("G") != 1:
        raise ValueError("layout must have exactly one goal cell 'G'")
    for name, p in (("forward_success", forward_success), ("turn_success", turn_success),
                    ("sensor_error", sensor_error)):
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"{name} must be in [0, 1], got {p!r}")
    cells = [(x, y) for y, r in enumerate(rows) for x, c in enumerate(r) if c != "#"]
    goal = next((x, y) for y, r in enumerate(rows) for x, c in enumerate(r) if c == "G")
    cell_index = {c: i for i, c in enumerate(cells)}

    def free(x, y):
        return 0 <= y < len(rows) and 0 <= x < len(rows[0]) and rows[y][x] != "#"

    S = 4 * len(cells)
    starts = np.array([4 * i + h for i, c in enumerate(cells) if c != goal for h in range(4)])
    restart = np.zeros(S)
    restart[starts] = 1.0 / len(starts)
    actions = ("stay", "forward", "turn-left", "turn-right", "turn-around")
    T = np.zeros((5, S, S))
    R = np.zeros((5, S))
    Z = np.zeros((5, S, 17))
    bits = np.array([[(k >> j) & 1 for j in range(4)] for k in range(16)])  # (16, 4)
    for i, (x, y) in enumerate(cells):
        for h in range(4):
            s = 4 * i + h
            if (x, y) == goal:  # every action restarts; the goal is seen as itself
                T[:, s] = restart
                Z[:, s, 16] = 1.0
                continue
            dx, dy = _STEP[h]
            ahead = (x + dx, y + dy)
            outcomes = {  # each action's (probability, next state)
                0: [(1.0, s)],
                1: ([(forward_success, 4 * cell_index[ahead] + h),
                     (1.0 - forward_success, s)] if free(*ahead) else [(1.0, s)]),
                2: [(turn_success, 4 * i + (h - 1) % 4), (1.0 - turn_success, s)],
                3: [(turn_success, 4 * i + (h + 1) % 4), (1.0 - turn_success, s)],
                4: [(turn_success, 4 * i + (h + 2) % 4), (1.0 - turn_success, s)],
            }
            for a, outs in outcomes.items():
                for p, s2 in outs:
                    T[a, s, s2] += p
                    if cells[s2 // 4] == goal:
                        R[a, s] += p
            # The walls sensed in s: front, left, back, right, each bit read wrong alone.
            walls = np.array([not free(x + _STEP[(h + k) % 4][0], y + _STEP[(h + k) % 4][1])
                              for k in (0, 3, 2, 1)], dtype=int)
            wrong = (bits != walls[None]).sum(axis=1)
            Z[:, s, :16] = sensor_error ** wrong * (1.0 - sensor_error) ** (4 - wrong)
    states = tuple(f"c{x}-{y}-{HEADINGS[h]}" for x, y in cells for h in range(4))
    observations = tuple(f"walls{k:04b}" for k in range(16)) + ("goal",)
    return POMDP(states, actions, observations, T, Z, R, discount, restart)


#: The 29 cells of Tag (Pineau, Gordon and Thrun 2003): a 10 x 2 floor with a 3 x 3 room
#: above its columns 5 to 7. ``#`` wall, ``.`` free.
TAG_MAP = (
    "#####...##",
    "#####...##",
    "#####...##",
    "..........",
    "..........",
)


def tag_avoid(layout: tuple[str, ...] = TAG_MAP, *, flee: float = 0.8,
              discount: float = 0.95) -> POMDP:
    """Returns a Tag model of TagAvoid's size (after Pineau, Gordon and Thrun 2003; our
    own rules where the paper leaves them open): a robot and an opponent on the free
    cells of ``layout``.

    A state is (robot cell, opponent cell or ``tagged``): 29 x 30 = 870 on the default
    map. Actions ``north``, ``south``, ``east``, ``west`` (the robot moves unless a wall
    is there; -1) and ``tag`` (+10 and the run ends if the opponent is on the robot's
    cell, else -10). Then the opponent, with probability ``flee``, moves one cell in one
    of the directions that take it farther (Manhattan distance) from the robot's new
    cell, each as likely (it stays where no such cell is free); otherwise it stays. The
    robot sees its own cell, or ``here`` when the opponent shares it (30 observations).
    The tagged states loop with reward 0 (terminal). Start: both cells uniform, apart
    or not, untagged.
    """
    rows = tuple(layout)
    if not rows or len({len(r) for r in rows}) != 1 or set("".join(rows)) - set("#."):
        raise ValueError("layout must be equal-length rows of '#' and '.'")
    if not 0.0 <= flee <= 1.0:
        raise ValueError(f"flee must be in [0, 1], got {flee!r}")
    cells = [(x, y) for y, r in enumerate(rows) for x, c in enumerate(r) if c == "."]
    index = {c: i for i, c in enumerate(cells)}
    N = len(cells)
    Q = N + 1  # the opponent's cell, or tagged (index N)
    S = N * Q
    moves = ((0, -1), (0, 1), (1, 0), (-1, 0))  # north, south, east, west (y down the map)

    def step(i, d):
        x, y = cells[i]
        return index.get((x + d[0], y + d[1]), i)

    def dist(i, j):
        return abs(cells[i][0] - cells[j][0]) + abs(cells[i][1] - cells[j][1])

    # The opponent's next cell from q when the robot is at r: a distribution over cells.
    flight = np.zeros((N, N, N))
    for r in range(N):
        for q in range(N):
            away = [step(q, d) for d in moves if step(q, d) != q
                    and dist(r, step(q, d)) > dist(r, q)]
            flight[r, q, q] += 1.0 - flee if away else 1.0
            for q2 in away:
                flight[r, q, q2] += flee / len(away)
    csr = []  # per action
    R = np.zeros((5, S))
    for a in range(5):
        rr, cc, vv = [], [], []
        for r in range(N):
            for q in range(Q):
                s = r * Q + q
                if q == N:  # tagged: the run is over
                    rr.append(s), cc.append(s), vv.append(1.0)
                    continue
                if a == 4:  # tag
                    if q == r:
                        rr.append(s), cc.append(r * Q + N), vv.append(1.0)
                        R[a, s] = 10.0
                        continue
                    r2 = r
                    R[a, s] = -10.0
                else:
                    r2 = step(r, moves[a])
                    R[a, s] = -1.0
                for q2 in np.flatnonzero(flight[r2, q]).tolist():
                    rr.append(s), cc.append(r2 * Q + q2), vv.append(flight[r2, q, q2])
        order = np.lexsort((cc, rr))
        rr, cc, vv = np.array(rr)[order], np.array(cc)[order], np.array(vv)[order]
        indptr = np.searchsorted(rr, np.arange(S + 1))
        csr.append((indptr, cc, vv))
    T = SparseTransitions(S, csr)
    seen = np.array([N if q == r else r for r in range(N) for q in range(Q)])
    seen[N::Q] = N  # tagged: "here"
    Z = np.zeros((5, S, N + 1))
    Z[:, np.arange(S), seen] = 1.0
    b0 = np.zeros(S)
    b0[[r * Q + q for r in range(N) for q in range(N)]] = 1.0 / (N * N)
    names = [f"{x}-{y}" for x, y in cells]
    states = tuple(f"r{a}o{b}" for a in names for b in names + ["tagged"])
    return POMDP(states, ("north", "south", "east", "west", "tag"),
                 tuple(f"at{n}" for n in names) + ("here",), T, Z, R, discount, b0)


#: The standard benchmark set of ``rover-mj bench pomdp --suite standard``, in order.
STANDARD_SUITE = ("tiger", "expertise", "expertise-strict", "hallway", "hallway2",
                  "tag-avoid", "rocksample-4-4", "rocksample-5-5", "rocksample-5-7",
                  "rocksample-7-8")
#: The strict expertise variant's request penalty (the sweep's strictest setting).
STRICT_REQUEST_PENALTY = -80.0


def benchmark(name: str) -> POMDP:
    """Returns the benchmark model called ``name``: a name of :data:`STANDARD_SUITE`, or
    ``rocksample-N-K`` for any published layout (:data:`STANDARD_LAYOUTS`)."""
    from .cassandra import read_pomdp
    from .expertise import EXPERTISE_MODEL, expertise_variant

    if name == "tiger":
        return tiger()
    if name == "expertise":
        return read_pomdp(EXPERTISE_MODEL)
    if name == "expertise-strict":
        return expertise_variant(request_penalty=STRICT_REQUEST_PENALTY)
    if name == "hallway":
        return hallway()
    if name == "hallway2":
        return hallway(HALLWAY2_MAP)
    if name == "tag-avoid":
        return tag_avoid()
    parts = name.split("-")
    if len(parts) == 3 and parts[0] == "rocksample" and all(p.isdigit() for p in parts[1:]):
        n, k = int(parts[1]), int(parts[2])
        if (n, k) in STANDARD_LAYOUTS:
            return rock_sample(n, k)
    known = ", ".join(STANDARD_SUITE[:6]) + ", " + ", ".join(
        f"rocksample-{n}-{k}" for n, k in STANDARD_LAYOUTS)
    raise ValueError(f"unknown benchmark model {name!r}; expected one of {known}")
