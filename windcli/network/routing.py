"""A capacitated radial collection tree for a layout without one (Esau-Williams).

Where a windIO plant has no ``electrical_collection_array`` (the windIO examples) or a layout comes
as coordinates only (``windcli park generate --layout``), windcli routes one: the Esau-Williams
heuristic for the capacitated minimum spanning tree [1], with the substations as roots and each
string's capacity the power the library's largest cable at the array voltage carries
(:func:`string_capacity_mw`). Lengths are straight lines; cable crossings are not prevented (the
heuristic rarely makes them on regular layouts; optiwindnet [2] designs crossing-free trees, and
``park generate --layout`` and ``park import`` use it where it is installed, :func:`route_tree`:
docs/park-tools.md).

Each section's cable is then the library's smallest cable whose ampacity holds the current of the
turbines it carries at rated power, unity power factor and nominal voltage (the sizing rule of
``park generate --array-kv``, docs/cables.md).

References
----------
.. [1] L. R. Esau, K. C. Williams, "On teleprocessing system design, Part II: a method for
   approximating the optimal network", IBM Systems Journal 5(3), 142-147, 1966.
.. [2] M. Cazzaro, "optiwindnet", github.com/DTUWindEnergy/optiwindnet (PyPI optiwindnet).
"""

from __future__ import annotations

import math

import numpy as np

from windcli.core.errors import InputError
from windcli.core.types import FloatArray, IntArray

#: the most turbines routed: Esau-Williams costs n^2 per join and n joins (measured on this
#: 2-core machine: 0.23 s for 300 turbines, 13.5 s for 1000); the largest farms have a few hundred
MAX_ROUTED_TURBINES = 1000


def string_capacity_mw(array_kv: float, material: str) -> float:
    """The power of the library's largest cable at ``array_kv``: sqrt(3) V I_max [MW at unity
    power factor]; a string may carry no more."""
    from windcli.network import cables

    choice = cables.cables(array_kv, material)
    if not choice:
        volts = sorted({c.voltage_kv for c in cables.library()})
        raise InputError("array_kv", "value", array_kv, f"one of {volts} kV (docs/cables.md)")
    return max(cables.rating_mva(c, array_kv) for c in choice)


def esau_williams(
    x_m: FloatArray,
    y_m: FloatArray,
    root_x_m: FloatArray,
    root_y_m: FloatArray,
    weight_mw: FloatArray,
    capacity_mw: float,
) -> IntArray:
    """Each turbine's upstream node (a turbine index, or ``-1 - k`` for root ``k``) in a radial
    tree whose subtrees hanging from a root each carry at most ``capacity_mw``.

    Esau-Williams [1]: start with every turbine on its own string to its nearest root; repeatedly
    join the pair (i, j) of different strings with the largest saving g(S_i) - d(i, j), where g
    is the length of string S_i's gate (its cable to the root), if the joined string's weight is
    within the capacity; stop when no join saves length. Vectorised over the pairs (n^2 per join,
    at most n joins: the arrays are small). [m]
    """
    x, y = np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float)
    w = np.asarray(weight_mw, dtype=float)
    n = x.size
    if n > MAX_ROUTED_TURBINES:
        raise InputError(
            "routing", "turbines", n, f"at most {MAX_ROUTED_TURBINES} turbines to route a tree for"
        )
    if w.max(initial=0.0) > capacity_mw:
        raise InputError(
            "routing", "turbine rating", float(w.max()), f"at most {capacity_mw:g} MW per string"
        )
    d = np.hypot(x[:, None] - x[None, :], y[:, None] - y[None, :])
    d_root = np.hypot(x[:, None] - np.asarray(root_x_m)[None, :], y[:, None] - root_y_m)
    nearest_root = np.argmin(d_root, axis=1)
    up = -1 - nearest_root  # every turbine its own string to its nearest root
    comp = np.arange(n)  # the string of each turbine (named by its gate turbine)
    gate_len = d_root[np.arange(n), nearest_root]  # per string (indexed by its gate turbine)
    load = w.copy()  # per string
    for _ in range(n):
        g = gate_len[comp]  # the gate length of each turbine's string
        saving = g[:, None] - d  # join i's string onto j: its gate goes, the edge i-j comes
        ok = (comp[:, None] != comp[None, :]) & (
            load[comp][:, None] + load[comp][None, :] <= capacity_mw * (1 + 1e-12)
        )
        saving = np.where(ok, saving, -np.inf)
        k = int(np.argmax(saving))
        i, j = divmod(k, n)
        if not saving[i, j] > 0.0:
            break
        ci, cj = int(comp[i]), int(comp[j])
        # re-root string ci at i (reverse the path from i to its gate), then hang i from j
        path = [i]
        while up[path[-1]] >= 0:
            path.append(int(up[path[-1]]))
        for a, b in zip(path[1:], path[:-1], strict=True):
            up[a] = b
        up[i] = j
        load[cj] += load[ci]
        comp[comp == ci] = cj
    return up.astype(np.int64)


#: the routers of :func:`route_tree`: optiwindnet's hybrid genetic search where installed
ROUTERS = ("auto", "optiwindnet", "esau-williams")
#: optiwindnet's HGS time limit [s] (measured on the ROWP regular layout, 7 turbines a string:
#: 139.58 km in 5 s against the published 139.48 km; docs/park-tools.md)
HGS_TIME_LIMIT_S = 5.0


def optiwindnet_installed() -> bool:
    import importlib.util

    return importlib.util.find_spec("optiwindnet") is not None


def optiwindnet_tree(
    x_m: FloatArray,
    y_m: FloatArray,
    root_x_m: FloatArray,
    root_y_m: FloatArray,
    weight_mw: FloatArray,
    capacity_mw: float,
    time_limit_s: float = HGS_TIME_LIMIT_S,
) -> IntArray:
    """Each turbine's upstream node (as :func:`esau_williams`) of optiwindnet's tree [2]: its
    hybrid-genetic-search router (``HGSRouter``), crossing-free, under ``capacity_mw`` per string
    (in turbines where all are rated alike, else in MW). Lengths stay straight lines: a detour
    optiwindnet routes around another cable is not kept."""
    try:
        from optiwindnet.api import HGSRouter, WindFarmNetwork
    except ImportError:
        raise InputError(
            "routing", "optiwindnet", "not installed", "pip install 'windcli[route]'"
        ) from None
    w = np.asarray(weight_mw, dtype=float)
    turbines = np.column_stack([x_m, y_m])
    roots = np.column_stack([root_x_m, root_y_m])
    kwargs: dict[str, object]
    if np.all(w == w[0]):
        kwargs = {"cables": [int(capacity_mw / w[0] * (1 + 1e-12))]}
    else:
        kwargs = {"cables": [capacity_mw], "turbine_powers": w.tolist(), "power_unit": "MW"}
    net = WindFarmNetwork(
        turbinesC=turbines,
        substationsC=roots,
        router=HGSRouter(time_limit=time_limit_s, seed=0),  # seeded: the same search each run
        **kwargs,
    )
    net.optimize()
    n_root = roots.shape[0]

    # optiwindnet numbers its R substations -R..-1 in their order (substation k is k - R);
    # windIO's and ours: -1 - k
    def ours(v: int) -> int:
        return v if v >= 0 else -1 - (v + n_root)

    return _parents(w.size, [(ours(int(a)), ours(int(b))) for a, b in net.S.edges])


def _parents(n: int, edges: list[tuple[int, int]]) -> IntArray:
    """Each turbine's upstream node in a tree given as undirected edges between turbines
    0..n-1 and roots -1 - k (root k), breadth first from the roots."""
    nbr: dict[int, list[int]] = {}
    for a, b in edges:
        nbr.setdefault(a, []).append(b)
        nbr.setdefault(b, []).append(a)
    up = np.full(n, n, dtype=np.int64)  # n: not reached
    queue = [r for r in nbr if r < 0]
    seen = set(queue)
    while queue:
        node = queue.pop(0)
        for other in nbr[node]:
            if other not in seen:
                seen.add(other)
                up[other] = node
                queue.append(other)
    if np.any(up == n):
        missing = np.flatnonzero(up == n).tolist()[:5]
        raise InputError("routing", "tree", missing, "a tree reaching every turbine")
    return up


def route_tree(
    x_m: FloatArray,
    y_m: FloatArray,
    root_x_m: FloatArray,
    root_y_m: FloatArray,
    weight_mw: FloatArray,
    capacity_mw: float,
    router: str = "auto",
) -> tuple[IntArray, str]:
    """A capacitated radial tree and the router that made it: ``optiwindnet`` (where installed;
    ``auto`` takes it then), else ``esau-williams``."""
    if router not in ROUTERS:
        raise InputError("router", "value", router, f"one of {list(ROUTERS)}")
    use = router if router != "auto" else (
        "optiwindnet" if optiwindnet_installed() else "esau-williams"
    )  # fmt: skip
    if use == "optiwindnet":
        if x_m.size > MAX_ROUTED_TURBINES:
            raise InputError("routing", "turbines", x_m.size, f"at most {MAX_ROUTED_TURBINES}")
        up = optiwindnet_tree(x_m, y_m, root_x_m, root_y_m, weight_mw, capacity_mw)
        return up, f"optiwindnet's HGS router ({HGS_TIME_LIMIT_S:g} s)"
    return esau_williams(x_m, y_m, root_x_m, root_y_m, weight_mw, capacity_mw), "Esau-Williams"


def downstream_mw(up: IntArray, weight_mw: FloatArray) -> FloatArray:
    """The power each turbine's upstream cable carries: its own and every turbine behind it."""
    n = up.size
    carried = np.asarray(weight_mw, dtype=float).copy()
    depth = np.zeros(n, dtype=np.int64)
    for i in range(n):  # the tree's depth of each node (routing once: not a hot path)
        k, steps = i, 0
        while up[k] >= 0:
            k, steps = int(up[k]), steps + 1
            if steps > n:
                raise InputError("routing", "tree", i, "a tree without loops")
        depth[i] = steps
    for i in np.argsort(-depth, kind="stable").tolist():
        if up[i] >= 0:
            carried[up[i]] += carried[i]
    return carried


def sized_edges(
    up: IntArray, weight_mw: FloatArray, array_kv: float, material: str
) -> tuple[IntArray, FloatArray, FloatArray]:
    """windIO's ``edges`` ([turbine, upstream, cable type]) of a routed tree and its cable types
    (cross-section [mm^2], current capacity [A]): per section the library's smallest cable for the
    current of the power it carries at unity power factor and nominal voltage."""
    from windcli.network import cables

    carried = downstream_mw(up, weight_mw)
    chosen = [
        cables.smallest_cable_for(p * 1e3 / (math.sqrt(3.0) * array_kv), array_kv, material)
        for p in carried.tolist()
    ]
    sizes = sorted({c.cross_section_mm2 for c in chosen})
    amps = {c.cross_section_mm2: c.ampacity_a for c in chosen}
    kind = np.array([sizes.index(c.cross_section_mm2) for c in chosen], dtype=np.int64)
    edges = np.column_stack([np.arange(up.size), up, kind]).astype(np.int64)
    return (
        edges,
        np.array(sizes, dtype=float),
        np.array([amps[s] for s in sizes], dtype=float),
    )
