"""The park's network as a tree rooted at the grid bus: what ``park show`` and ``park draw`` walk.

A breadth-first spanning tree from the grid bus (the PCC). For a radial park every branch is a
tree edge; for a meshed park the branches left over close loops and are listed as ``ties``.
Children keep the file order of the branches, so the drawing follows the file.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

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

    def order(self) -> list[int]:
        """Buses in depth-first pre-order from the root (the order of the text drawing)."""
        seen: list[int] = []
        stack = [self.root]
        while stack:
            b = stack.pop()
            seen.append(b)
            stack.extend(child for _, child in reversed(self.children[b]))
        return seen


def spanning_tree(park: Park) -> Tree:
    """Breadth-first spanning tree of ``park`` from its grid bus."""
    nb = park.n_bus
    adjacency: list[list[tuple[int, int]]] = [[] for _ in range(nb)]
    for k, (f, t) in enumerate(zip(park.branch_from, park.branch_to, strict=True)):
        adjacency[int(f)].append((k, int(t)))
        adjacency[int(t)].append((k, int(f)))
    parent = np.full(nb, -1, dtype=np.int64)
    via = np.full(nb, -1, dtype=np.int64)
    depth = np.zeros(nb, dtype=np.int64)
    children: list[list[tuple[int, int]]] = [[] for _ in range(nb)]
    visited = np.zeros(nb, dtype=bool)
    used = np.zeros(park.n_branch, dtype=bool)
    root = park.grid_bus
    visited[root] = True
    queue = deque([root])
    while queue:
        b = queue.popleft()
        for k, other in adjacency[b]:
            if visited[other]:
                continue
            visited[other] = True
            used[k] = True
            parent[other], via[other], depth[other] = b, k, depth[b] + 1
            children[b].append((k, other))
            queue.append(other)
    return Tree(
        root=root,
        parent=parent,
        via=via,
        depth=depth,
        children=tuple(tuple(c) for c in children),
        ties=tuple(int(k) for k in np.flatnonzero(~used)),
    )
