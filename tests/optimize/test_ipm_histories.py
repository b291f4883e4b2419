"""The history guard: our interior point method's iterations on fixed problems are those recorded
in tests/data (tests/ipm_histories.py records them).

* The sparse (SuperLU) path, recorded before solve_ipm was split into its parts: every recorded
  quantity (objective, residuals, mu, sigma, step lengths, delta_w, backtracks) must agree to
  1e-12 relative. Why 1e-12 and not exact: a refactor that keeps the arithmetic gives
  bit-identical numbers on one machine (it does here: the split changed no bit), but the numbers
  pass through SuperLU and BLAS (dot products, norms) whose summation order may differ between
  library builds; a change of the method's arithmetic changes the first iterations at 1e-8 or
  more and then the step lengths and iteration counts, far above 1e-12.
* The L D L^T sparse path (optimize/ipm/serial_ldl.py, the default sparse path where its
  kernel is compiled), recorded when it was added: 1e-12 relative, for the same reason.
* The default options (the dense LAPACK path below IPMOptions.dense_threshold rows), recorded
  when the dense path was added: 1e-12 relative as well, for the same reason.
* The two paths against each other: the same statuses and iteration counts, and every quantity
  within 1e-4 of its largest value over the run. Not 1e-12: the dense factorisation sums in
  another order (round-off at 1e-16 relative, amplified where residuals are at round-off level,
  e.g. a primal infeasibility of 3.6e-15 against 1.8e-15), and on the paper's case a the sparse
  path's static diagonal pivots meet a zero pivot (the loss variables have no Hessian entry when
  p3 = 0) and regularise with delta_w = 1e-4..1e-7, which the dense Bunch-Kaufman factor does
  not need; measured, the trajectories then differ by at most 3e-5 of their scale.
"""

from __future__ import annotations

import json

import pytest
from ipm_histories import CASES, FIELDS, RECORDS, history

RECORDED = {k: json.loads(path.read_text(encoding="utf-8")) for k, (path, _) in RECORDS.items()}
REL = 1e-12  # see the module docstring
CROSS = 1e-4  # see the module docstring


def test_every_case_is_recorded() -> None:
    for doc in RECORDED.values():
        assert set(doc) == set(CASES)


@pytest.mark.parametrize("which", sorted(RECORDS))
@pytest.mark.parametrize("name", sorted(CASES))
def test_history_unchanged(name: str, which: str) -> None:
    want = RECORDED[which][name]
    got = history(name, RECORDS[which][1])
    assert got["status"] == want["status"]
    assert got["iterations"] == want["iterations"]
    assert len(got["history"]) == len(want["history"])
    for k, (g, w) in enumerate(zip(got["history"], want["history"], strict=True)):
        for field in FIELDS:
            assert g[field] == pytest.approx(w[field], rel=REL, abs=1e-300), (
                f"{name} ({which}): iteration {k + 1}, {field}"
            )
    assert got["objective"] == pytest.approx(want["objective"], rel=REL, abs=1e-300)


@pytest.mark.parametrize("name", sorted(CASES))
def test_dense_and_sparse_paths_agree(name: str) -> None:
    sparse, dense = RECORDED["sparse"][name], RECORDED["default"][name]
    assert dense["status"] == sparse["status"]
    assert dense["iterations"] == sparse["iterations"]
    for field in FIELDS:
        if field in ("delta_w", "backtracks"):
            continue  # the regularisation differs on case a (docstring)
        scale = max(abs(h[field]) for h in sparse["history"]) or 1.0
        for k, (d, s) in enumerate(zip(dense["history"], sparse["history"], strict=True)):
            assert abs(d[field] - s[field]) <= CROSS * scale, f"{name}: iteration {k + 1}, {field}"


#: the two sparse paths against each other: the same pivots in the same order (static diagonal
#: pivots in SuperLU's MMD order), only the summation order of the factorisation, the solves and
#: the refinement differs; measured when the L D L^T path was recorded, at most 1.7e-10 of a
#: quantity's scale (sigma on meshed_2x5; sigma = (mu_aff/mu)^3 amplifies round-off threefold).
#: 1e-8: two decades above, far below what a change of the method moves (1e-4 or more).
LDL_CROSS = 1e-8


@pytest.mark.parametrize("name", sorted(CASES))
def test_ldl_and_superlu_paths_agree(name: str) -> None:
    superlu, ldl = RECORDED["sparse"][name], RECORDED["ldl"][name]
    assert ldl["status"] == superlu["status"]
    assert ldl["iterations"] == superlu["iterations"]
    for field in FIELDS:
        scale = max(abs(h[field]) for h in superlu["history"]) or 1.0
        for k, (a, b) in enumerate(zip(ldl["history"], superlu["history"], strict=True)):
            assert abs(a[field] - b[field]) <= LDL_CROSS * scale, f"{name}: iteration {k + 1}"
