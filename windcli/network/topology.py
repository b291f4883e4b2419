"""The park's network as a tree rooted at the grid bus: what ``park show`` and ``park draw`` walk.

A breadth-first spanning tree from the grid bus (the PCC), by ``scipy.sparse.csgraph``. For a
radial park every branch is a tree edge; for a meshed park the branches left over close loops and
are listed as ``ties``. Children keep the file order of the branches, so the drawing follows the
file.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order, depth_first_order

from windcli.core.types import IntArray
from windcli.network.park import Park


@dataclass(frozen=True)
class Tree:
    """Spanning tree of a park's buses rooted at the grid bus.

    ``parent[b]`` is the parent bus of bus ``b`` (-1 at the root), ``via[b]`` the branch index
    that reaches it (-1 at the root), ``depth[b]`` the number of branches from the root.
    ``children[b]`` lists (branch, bus) pairs in file order; ``ties`` the branches not in the tree.
    """

    root: int
    parent: IntArray
    via: IntArray
    depth: IntArray
    children: tuple[tuple[tuple[int, int], ...], ...]
    ties: tuple[int, ...]

    @property
    def is_radial(self) -> bool:
        return not self.ties

    def subtree_sizes(self) -> IntArray:
        """The number of buses in the subtree of each bus (itself included; 1 at a leaf)."""
        size = np.ones(len(self.parent), dtype=np.int64)
        for b in reversed(self.order()):
            if self.parent[b] >= 0:
                size[self.parent[b]] += size[b]
        return size

    def order(self) -> list[int]:
        """Buses in depth-first pre-order from the root (the order of the text drawing)."""
        n = len(self.parent)
        kids = [c for cs in self.children for _, c in cs]
        indptr = np.cumsum([0, *(len(cs) for cs in self.children)])
        tree = sp.csr_array((np.ones(len(kids)), np.asarray(kids, dtype=np.int32), indptr), (n, n))
        return [int(b) for b in depth_first_order(tree, self.root, return_predecessors=False)]


def _adjacency(n_bus: int, f: IntArray, t: IntArray) -> sp.csr_array:
    """The branches as a graph over the buses, both directions, each bus's neighbours in branch
    file order (csgraph's searches visit a row's entries in their stored order)."""
    head, tail = np.concatenate([f, t]), np.concatenate([t, f])
    branch = np.tile(np.arange(len(f)), 2)
    perm = np.lexsort((branch, head))
    indptr = np.concatenate([[0], np.cumsum(np.bincount(head, minlength=n_bus))])
    graph = sp.csr_array((np.ones(head.size), tail[perm].astype(np.int32), indptr), (n_bus, n_bus))
    return graph


def spanning_tree(park: Park) -> Tree:
    """Breadth-first spanning tree of ``park`` from its grid bus.

    A bus's parent is the first bus in breadth-first order with a branch to it; of parallel
    branches the first in the file is the tree edge, the others are ties.
    """
    nb, root = park.n_bus, park.grid_bus
    f, t = np.asarray(park.branch_from, np.int64), np.asarray(park.branch_to, np.int64)
    graph = _adjacency(nb, f, t)
    order, pred = breadth_first_order(graph, root, directed=True, return_predecessors=True)
    parent = np.where(pred < 0, -1, pred).astype(np.int64)
    depth = np.zeros(nb, dtype=np.int64)
    for b in order[1:]:
        depth[b] = depth[parent[b]] + 1
    # the tree edge into a bus: the first branch in the file between it and its parent
    head, tail = np.concatenate([f, t]), np.concatenate([t, f])
    branch = np.tile(np.arange(park.n_branch), 2)
    edge = parent[tail] == head
    via = np.full(nb, park.n_branch, dtype=np.int64)
    np.minimum.at(via, tail[edge], branch[edge])
    via[parent < 0] = -1
    used = np.zeros(park.n_branch, dtype=bool)
    used[via[via >= 0]] = True
    reached = np.flatnonzero(parent >= 0)
    reached = reached[np.lexsort((via[reached], parent[reached]))]
    children: list[list[tuple[int, int]]] = [[] for _ in range(nb)]
    for c in reached:
        children[parent[c]].append((int(via[c]), int(c)))
    return Tree(
        root=root,
        parent=parent,
        via=via,
        depth=depth,
        children=tuple(tuple(c) for c in children),
        ties=tuple(int(k) for k in np.flatnonzero(~used)),
    )
