"""Random dispatch steps of a park (requests and availabilities, some turbines stopped), shared
by the batched dispatch's tests and the compiled kernel's."""

from __future__ import annotations

import numpy as np

from windcli.dispatch.problem import Request
from windcli.resource.availability import rated_power_mw, resolve_availability


def random_steps(park, n: int, seed: int):
    rng = np.random.default_rng(seed)
    rated = np.asarray(rated_power_mw(park), dtype=float)
    requests, avail = [], []
    for _ in range(n):
        po = rng.uniform(0.2, 1.0, park.n_turbine) * rated
        po[rng.random(park.n_turbine) < 0.125] = 0.0
        av = resolve_availability(park, available_mw=list(po))
        p = float(rng.uniform(0.3, 1.1) * av.p_max_mw.sum())
        requests.append(Request(p, float(rng.uniform(-0.3, 0.3) * p)))
        avail.append(av)
    return requests, avail
