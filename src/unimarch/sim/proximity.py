"""How close robots come to each other: the minimum centre-to-centre distance at every sample.

Nothing in the paper keeps robots apart (its experiment's set-up drives two of them within 2 cm under
eta2), so every result reports its closest approach and the contacts for a robot radius. The cost is
linear in the number of samples; per sample it is a vectorised all-pairs computation for small groups and
a k-d tree (``scipy.spatial.cKDTree``) query of each robot's nearest neighbour for large ones, so it is not
quadratic in n.
"""

from __future__ import annotations

import numpy as np

__all__ = ["closest_pairs", "BRUTE_FORCE_ROBOTS", "proximity_summary"]

#: Up to this many robots the pairs are computed all at once (n^2 / 2 distances per sample, vectorised).
BRUTE_FORCE_ROBOTS = 48
_CHUNK_ELEMENTS = 2_000_000  # samples x pairs per vectorised chunk (memory bound of the brute force)


def closest_pairs(z: np.ndarray, *, method: str = "auto") -> tuple[np.ndarray, np.ndarray]:
    """Minimum distance between two robots and which two, at every sample.

    Parameters
    ----------
    z : array (K, n, 2)
        Positions of the n robots at K samples.
    method : {"auto", "pairs", "tree"}
        ``"pairs"`` all pairs (vectorised), ``"tree"`` a k-d tree per sample; ``"auto"`` picks by n.

    Returns
    -------
    distance : array (K,)
        ``min_{i<j} |z_i - z_j|`` (``inf`` for a single robot).
    pair : array (K, 2) of int
        The array indices ``(i, j)``, ``i < j``, of the closest pair (``-1`` for a single robot).
    """
    z = np.asarray(z, dtype=float)
    K, n = z.shape[:2]
    if n < 2:
        return np.full(K, np.inf), np.full((K, 2), -1, dtype=np.int64)
    if method == "pairs" or (method == "auto" and n <= BRUTE_FORCE_ROBOTS):
        return _pairs(z)
    return _tree(z)


def _pairs(z):
    K, n = z.shape[:2]
    i, j = np.triu_indices(n, 1)
    dist = np.empty(K)
    pair = np.empty((K, 2), dtype=np.int64)
    step = max(1, _CHUNK_ELEMENTS // i.size)
    for a in range(0, K, step):
        d = z[a : a + step, i] - z[a : a + step, j]
        d2 = np.einsum("kpc,kpc->kp", d, d)
        best = np.argmin(d2, axis=1)
        dist[a : a + step] = np.sqrt(d2[np.arange(best.size), best])
        pair[a : a + step, 0], pair[a : a + step, 1] = i[best], j[best]
    return dist, pair


def _tree(z):
    from scipy.spatial import cKDTree

    K = z.shape[0]
    dist = np.empty(K)
    pair = np.empty((K, 2), dtype=np.int64)
    for k in range(K):
        d, idx = cKDTree(z[k]).query(z[k], k=2)
        who = int(np.argmin(d[:, 1]))
        other = int(idx[who, 1])
        dist[k] = d[who, 1]
        pair[k] = sorted((who, other))
    return dist, pair


def proximity_summary(
    t: np.ndarray, weight: np.ndarray, distance: np.ndarray, pair: np.ndarray, radius: float | None
) -> dict:
    """The closest approach over a run and, given a robot radius, the contacts (distance < 2 radius).

    ``weight`` are the samples' quadrature weights (the time each sample stands for); the time in contact
    is their sum over the samples in contact. Robots are named by paper number (R1..Rn).
    """
    finite = np.isfinite(distance)
    out: dict = {"min_distance": None, "min_distance_pair": None, "min_distance_t": None}
    if np.any(finite):
        k = int(np.argmin(np.where(finite, distance, np.inf)))
        out.update(
            min_distance=float(distance[k]),
            min_distance_pair=[f"R{int(p) + 1}" for p in pair[k]],
            min_distance_t=float(t[k]),
        )
    if radius is None:
        return out
    touching = finite & (distance < 2.0 * radius)
    out["radius"] = float(radius)
    out["contact_distance"] = 2.0 * float(radius)
    out["time_in_contact"] = float(np.sum(np.asarray(weight)[touching]))
    first = int(np.argmax(touching)) if np.any(touching) else None
    out["first_contact_t"] = None if first is None else float(t[first])
    out["first_contact_pair"] = None if first is None else [f"R{int(p) + 1}" for p in pair[first]]
    out["contact"] = first is not None
    return out
