"""K-means clustering plus genetic-algorithm tours (the seed paper, Sec. III-A), and static
deployments at K-means centres or above users."""
from __future__ import annotations

import functools
import itertools
import pickle
import time

import numpy as np

from ..quiet import quiet_warnings
from ..scenario import as_rng
from .common import MARGIN, hover_trajectory, min_separation, separate

__all__ = ["kmeans_clusters", "ga_tour", "tour_length", "kmeans_trajectory",
           "static_positions", "static_trajectory", "hover_positions", "hover_trajectory_users",
           "kmeans_circle_trajectory", "hover_tour_trajectory", "hover_above_user_trajectory"]


def kmeans_clusters(users, n_clusters, rng):
    """K-means (scikit-learn) labels (K,) and centres (C, 2) of the users, C = min(M, K).

    One integer is drawn from ``rng`` as K-means' seed. The clustering is a function of the
    users, C and that seed, and is computed once for each (the portfolio's members that
    cluster share it)."""
    users = np.asarray(users, dtype=float)
    c = min(n_clusters, len(users))
    seed = int(as_rng(rng).integers(2**31 - 1))
    labels, centres = _kmeans(users.tobytes(), users.shape, c, seed)
    return labels.copy(), centres.copy()


@functools.lru_cache(maxsize=32)
def _kmeans(data, shape, c, seed):
    from sklearn.cluster import KMeans

    users = np.frombuffer(data, dtype=float).reshape(shape)
    with quiet_warnings():  # ConvergenceWarning for duplicate points
        km = KMeans(n_clusters=c, n_init=10, random_state=seed).fit(users)
    return km.labels_.copy(), km.cluster_centers_.copy()


def tour_length(points, order):
    """Length of the closed tour visiting ``points`` in ``order``."""
    p = np.asarray(points)[list(order)]
    return float(np.sum(np.linalg.norm(p - np.roll(p, -1, axis=0), axis=1)))


def _order_crossover(a, b, rng):
    """Order crossover of two tours (lists of int): ``a``'s genes i..j in place, the others in
    ``b``'s order."""
    n = len(a)
    i, j = sorted(rng.choice(n, size=2, replace=False))
    segment = a[i:j + 1]
    taken = set(segment)
    rest = [g for g in b if g not in taken]
    return rest[:i] + segment + rest[i:]


def _tour_lengths(d, pop):
    """Lengths of closed tours: ``d`` (n, n) distances, ``pop`` (P, n) visiting orders; (P,)."""
    return d[pop, np.roll(pop, -1, axis=1)].sum(axis=1)


#: Tours already found: (points, shape, GA settings, generator state) -> (order, generator
#: state after the search); only complete searches are kept (see :func:`ga_tour`).
_TOURS = {}
_TOURS_KEPT = 256


def ga_tour(points, rng=None, population=60, generations=150, mutation=0.3, elite=4, deadline=None):
    """Shortest closed tour through ``points`` by a genetic algorithm.

    Permutation genes, tournament selection, order crossover, inversion mutation and elitism.
    For up to 8 points the result is checked against exhaustive enumeration, so it is optimal.
    ``deadline`` (a ``time.perf_counter()`` value): no generation begins after it; the best tour
    so far is returned (still checked by enumeration for up to 8 points).

    The search is a function of the points, the settings and the generator's state. A search
    that ran all its generations is remembered (the last few hundred): called again with the
    same points, settings and generator state (as the portfolio's members that share K-means
    clusters do), the same tour is returned at once, whatever ``deadline`` (it is never worse
    than a search cut short), and the generator is left in the state the search left it in, so
    the result and every later draw are those of a search run to its end.

    Returns
    -------
    order : ndarray of int, the visiting order (a closed tour: it returns to ``order[0]``).
    """
    pts = np.asarray(points, dtype=float)
    n = len(pts)
    if n <= 3:
        return np.arange(n)
    gen = as_rng(rng)
    key = (pts.tobytes(), pts.shape, population, generations, mutation, elite, pickle.dumps(gen.bit_generator.state))
    known = _TOURS.get(key)
    if known is not None:
        gen.bit_generator.state = known[1]
        return known[0].copy()
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)

    pop = [gen.permutation(n).tolist() for _ in range(population)]
    fit = _tour_lengths(d, np.array(pop))
    complete = True
    for _ in range(generations):
        if deadline is not None and time.perf_counter() >= deadline:
            complete = False
            break
        order = np.argsort(fit)
        new = [list(pop[k]) for k in order[:elite]]
        scores = fit.tolist()
        while len(new) < population:
            parents = []
            for _ in range(2):  # tournaments of three; the first of equals wins, as argmin
                cand = gen.choice(population, size=3, replace=False).tolist()
                parents.append(pop[min(cand, key=scores.__getitem__)])
            child = _order_crossover(parents[0], parents[1], gen)
            if gen.random() < mutation:
                i, j = sorted(gen.choice(n, size=2, replace=False))
                child[i:j + 1] = child[i:j + 1][::-1]
            new.append(child)
        pop = new
        fit = _tour_lengths(d, np.array(pop))
    best = np.array(pop[int(np.argmin(fit))])
    if n <= 8:  # small enough to confirm by enumeration (fixing the first city)
        best_len = _tour_lengths(d, best[None])[0]
        perms = np.array(list(itertools.permutations(range(1, n))))
        tours = np.column_stack([np.zeros(len(perms), dtype=int), perms])
        lengths = _tour_lengths(d, tours)
        shorter = np.flatnonzero(lengths < best_len - 1e-12)
        if len(shorter):  # the first enumerated tour shorter than the one before it, in turn
            best = _first_improvements(tours, lengths, shorter, best_len)
    if complete:
        if len(_TOURS) >= _TOURS_KEPT:
            _TOURS.pop(next(iter(_TOURS)))
        _TOURS[key] = (best.copy(), gen.bit_generator.state)
    return best


def _first_improvements(tours, lengths, candidates, start):
    """The tour a scan of ``tours`` in order ends with when it keeps each tour shorter by
    1e-12 than the one kept before (starting from a tour of length ``start``)."""
    kept, kept_len = None, start
    for t in candidates:
        if lengths[t] < kept_len - 1e-12:
            kept, kept_len = tours[t], lengths[t]
    return np.asarray(kept)


def _lay_along_tour(vertices, n_slots, max_len):
    """N points equally spaced in arc length along the closed polygon; point N-1 == point 0.

    If the polygon is longer than ``max_len`` it is first scaled about its centre to fit.
    """
    v = np.asarray(vertices, dtype=float)
    if len(v) == 1:
        return np.repeat(v, n_slots, axis=0)
    closed = np.vstack([v, v[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    length = seg.sum()
    if length <= 0:
        return np.repeat(v[:1], n_slots, axis=0)
    if length > max_len:
        c = v.mean(axis=0)
        scale = max_len / length
        closed = c + scale * (closed - c)
        seg = seg * scale
        length = seg.sum()
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.linspace(0.0, length, n_slots)
    x = np.interp(s, cum, closed[:, 0])
    y = np.interp(s, cum, closed[:, 1])
    out = np.column_stack([x, y])
    out[-1] = out[0]
    return out


def _cluster_centres(scenario, rng):
    labels, centres = kmeans_clusters(scenario.users, scenario.n_uavs, rng)
    m = scenario.n_uavs
    if len(centres) < m:  # more UAVs than users: park the extra ones near the users' centre
        extra = np.repeat(scenario.centre[None], m - len(centres), axis=0)
        centres = np.vstack([centres, extra])
    return labels, centres


def kmeans_trajectory(scenario, rng=None, use_ga=True, deadline=None):
    """K-means clusters, a GA tour per cluster, scaled to fit V_max T: shape (M, N, 2) [m].

    With ``use_ga=False`` each cluster's users are visited in a random order (the seed's
    "without GA" variant, Fig. 5a). Tours closer than d_min are shrunk towards their (separated)
    centres just enough to keep every pair of UAVs d_min apart. ``deadline`` (a
    ``time.perf_counter()`` value) cuts the GA short (:func:`ga_tour`).
    """
    gen = as_rng(rng)
    n = scenario.n_slots
    max_len = scenario.max_step * (n - 1) * (1 - MARGIN)

    def path(members):
        order = ga_tour(members, gen, deadline=deadline) if use_ga else gen.permutation(len(members))
        return _lay_along_tour(members[order], n, max_len)

    return _cluster_paths(scenario, gen, path)


def _cluster_paths(scenario, gen, path_of):
    """One closed path per K-means cluster, ``path_of(members (C, 2)) -> (N, 2)`` [m]; a UAV
    without users hovers at its centre; collisions repaired. Shape (M, N, 2) [m]."""
    m, n = scenario.n_uavs, scenario.n_slots
    labels, centres = _cluster_centres(scenario, gen)
    paths = []
    for c in range(m):
        members = scenario.users[labels == c] if c < labels.max() + 1 else np.empty((0, 2))
        if len(members) == 0:
            paths.append(np.repeat(centres[c][None], n, axis=0))
            continue
        paths.append(path_of(members))
    return _repair_collisions(np.stack(paths), scenario.d_min, gen)


def _repair_collisions(q, d_min, rng):
    m = q.shape[0]
    if m < 2 or d_min <= 0 or min_separation(q) >= d_min * (1 + MARGIN):
        return q
    centres = q.mean(axis=1)
    new_centres = separate(centres, d_min, rng)
    shifted = q + (new_centres - centres)[:, None, :]

    def scaled(s):
        return new_centres[:, None, :] + s * (shifted - new_centres[:, None, :])

    if min_separation(shifted) >= d_min * (1 + MARGIN):
        return shifted
    lo, hi = 0.0, 1.0  # scale 0 is the static, separated arrangement: always feasible
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        if min_separation(scaled(mid)) >= d_min * (1 + MARGIN):
            lo = mid
        else:
            hi = mid
    out = scaled(lo)
    out[:, -1] = out[:, 0]
    return out


def static_positions(scenario, rng=None):
    """K-means centres kept d_min apart, shape (M, 2) [m]."""
    gen = as_rng(rng)
    _, centres = _cluster_centres(scenario, gen)
    return separate(centres, scenario.d_min, gen)


def static_trajectory(scenario, rng=None):
    """UAVs hovering at :func:`static_positions`, shape (M, N, 2) [m]."""
    return hover_trajectory(static_positions(scenario, rng), scenario.n_slots)


def hover_positions(scenario, rng=None):
    """Each UAV above a distinct user (the one nearest its K-means centre), kept d_min apart."""
    gen = as_rng(rng)
    labels, centres = _cluster_centres(scenario, gen)
    taken = set()
    pos = []
    for c in centres:
        order = np.argsort(np.linalg.norm(scenario.users - c, axis=1))
        pick = next((int(k) for k in order if int(k) not in taken), int(order[0]))
        taken.add(pick)
        pos.append(scenario.users[pick])
    return separate(np.array(pos), scenario.d_min, gen)


def hover_trajectory_users(scenario, rng=None):
    """UAVs hovering above users (see :func:`hover_positions`), shape (M, N, 2) [m]."""
    return hover_trajectory(hover_positions(scenario, rng), scenario.n_slots)


def kmeans_circle_trajectory(scenario, rng=None):
    """Circles about the K-means centres, sized from V_max T: shape (M, N, 2) [m].

    Each UAV flies a circle about its cluster's centre with radius
    ``min(V_max T / (2 pi), r_c)``, where ``r_c`` is the largest distance from the centre to a
    user of the cluster (a one-user cluster gives a hover above that user's centre), capped so
    that the chord flown per slot stays within S_max. Circles closer than d_min are separated
    and shrunk as for :func:`kmeans_trajectory`.
    """
    gen = as_rng(rng)
    m, n = scenario.n_uavs, scenario.n_slots
    labels, centres = _cluster_centres(scenario, gen)
    chord_cap = scenario.max_step * (1 - MARGIN) / (2 * np.sin(np.pi / (n - 1)))
    theta = 2 * np.pi * np.arange(n) / (n - 1)
    ring = np.column_stack([np.cos(theta), np.sin(theta)])
    q = np.empty((m, n, 2))
    for c in range(m):
        members = scenario.users[labels == c]
        r_c = float(np.max(np.linalg.norm(members - centres[c], axis=1))) if len(members) else 0.0
        r = min(scenario.v_max * scenario.period / (2 * np.pi), r_c, chord_cap)
        q[c] = centres[c] + r * ring
    q[:, -1] = q[:, 0]
    return _repair_collisions(q, scenario.d_min, gen)


def _hover_and_fly(points, n_slots, step):
    """Closed path through ``points`` (in order): fly each leg in straight steps of at most
    ``step``, spend the remaining slots hovering above the points, shared equally.

    Returns (N, 2) [m], or None if the legs alone need more than N - 1 steps.
    """
    pts = np.asarray(points, dtype=float)
    c = len(pts)
    if c == 1:
        return np.repeat(pts, n_slots, axis=0)
    nxt = np.roll(pts, -1, axis=0)
    legs = np.linalg.norm(nxt - pts, axis=1)
    fly = np.maximum(np.ceil(legs / step - 1e-12).astype(int), 1)
    spare = (n_slots - 1) - int(fly.sum())
    if spare < 0:
        return None
    hover = np.full(c, spare // c)
    hover[: spare % c] += 1
    out = [pts[0]]
    for i in range(c):
        out.extend([pts[i]] * int(hover[i]))
        frac = np.arange(1, fly[i] + 1) / fly[i]
        out.extend(pts[i] + frac[:, None] * (nxt[i] - pts[i]))
    q = np.asarray(out)
    q[-1] = q[0]
    return q


def hover_tour_trajectory(scenario, rng=None, deadline=None):
    """Hover-and-fly tours: shape (M, N, 2) [m].

    K-means clusters, the GA's shortest tour through each cluster's users, flown at full speed
    between hover points above the users, the spare time shared equally among the users of
    the cluster. A tour too long to fly in the period is laid along its scaled-down path as in
    :func:`kmeans_trajectory`. Collisions are repaired as there; ``deadline`` as there.
    """
    gen = as_rng(rng)
    n = scenario.n_slots
    step = scenario.max_step * (1 - 10 * MARGIN)
    max_len = scenario.max_step * (n - 1) * (1 - MARGIN)

    def path(members):
        order = ga_tour(members, gen, deadline=deadline)
        flown = _hover_and_fly(members[order], n, step)
        return flown if flown is not None else _lay_along_tour(members[order], n, max_len)

    return _cluster_paths(scenario, gen, path)


def hover_above_user_trajectory(scenario, user, rng=None):
    """UAV 1 hovering above user ``user``, the others at :func:`hover_positions` (kept d_min
    apart): shape (M, N, 2) [m]. With one UAV and the ``mean`` objective, hovering above any
    single user is optimal."""
    gen = as_rng(rng)
    pos = hover_positions(scenario, gen)
    pos[0] = scenario.users[int(user)]
    if scenario.n_uavs > 1:
        others = separate(np.vstack([pos[:1], pos[1:]]), scenario.d_min, gen)
        shift = others[0] - pos[0]
        pos = others - shift  # keep UAV 1 exactly above its user
    return hover_trajectory(pos, scenario.n_slots)
