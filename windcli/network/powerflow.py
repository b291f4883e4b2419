"""Newton-Raphson AC power flow in polar coordinates with a sparse Jacobian.

The grid bus is the slack (infinite bus: V and angle fixed); every other bus is a PQ bus whose
net injection S_spec = P + jQ [pu, generation positive] is given. Mismatch:

    F(theta, V) = S(V) - S_spec,   S = V conj(Ybus V)     (the "well-known load flow equations"
                                                          the paper cites from Kundur [9])

solved for the angles and magnitudes of all non-slack buses (Kundur, sec. 6.4).

With a Thevenin grid (``[grid] s_sc_mva``; windcli/network/thevenin.py) the slack is the source
bus behind Z_th, appended after the park's buses; the PCC (the file's grid bus) is then a PQ bus
with no injection, and what the park delivers is the power entering Z_th at the PCC. The arrays
of the result then hold ``n_bus + 1`` entries (the source last). Without it (the default) nothing
changes: the grid bus is the slack.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from windcli.core.pattern import Pattern
from windcli.core.static_lu import StaticLU
from windcli.core.types import ComplexArray, FloatArray
from windcli.network.batch_forms import terms_batch
from windcli.network.forms import VoltageForm
from windcli.network.park import Park
from windcli.network.thevenin import delivery_branch, thevenin_network
from windcli.network.ybus import Admittance, build_admittance


@dataclass(frozen=True)
class BranchFlows:
    """Complex power entering each branch at its from and to ends [pu]; losses [pu]."""

    s_from_pu: ComplexArray
    s_to_pu: ComplexArray

    @property
    def p_loss_pu(self) -> FloatArray:
        return np.asarray((self.s_from_pu + self.s_to_pu).real)

    @property
    def q_loss_pu(self) -> FloatArray:
        return np.asarray((self.s_from_pu + self.s_to_pu).imag)


@dataclass(frozen=True)
class PowerFlowResult:
    """Solution of an AC power flow. ``s_bus_pu`` is each bus's net injection into the network;
    at the grid bus, ``-s_bus_pu[grid]`` is what the park delivers to the grid."""

    converged: bool
    iterations: int
    max_mismatch_pu: float
    v_pu: FloatArray
    theta_rad: FloatArray
    s_bus_pu: ComplexArray
    flows: BranchFlows
    grid_bus: int
    #: the Thevenin branch Z_th (its from end is the PCC), or None for an infinite bus
    delivery_branch: int | None = None

    @property
    def delivered_pu(self) -> complex:
        """P + jQ delivered by the park to the grid at the PCC [pu]: minus the grid bus's
        injection for an infinite bus, the power entering Z_th at the PCC for a Thevenin grid."""
        if self.delivery_branch is not None:
            return complex(self.flows.s_from_pu[self.delivery_branch])
        return complex(-self.s_bus_pu[self.grid_bus])


def branch_flows(adm: Admittance, v: ComplexArray) -> BranchFlows:
    """Power entering each branch at both ends for bus voltages ``v``."""
    return BranchFlows(
        s_from_pu=(adm.cf @ v) * np.conj(adm.yf @ v),
        s_to_pu=(adm.ct @ v) * np.conj(adm.yt @ v),
    )


class PowerFlowModel:
    """Newton-Raphson power flow of one park, with the Jacobian pattern built once.

    Parameters
    ----------
    park : Park
    adm : Admittance, optional
        Precomputed admittance matrices of the network the equations see
        (:func:`~windcli.network.thevenin.thevenin_network`); for a Thevenin park an admittance
        of the file's branches alone is rebuilt with Z_th.

    Attributes
    ----------
    net : Park
        The network solved: ``park`` itself, or ``park`` with the Thevenin source bus and Z_th.
    """

    def __init__(self, park: Park, adm: Admittance | None = None) -> None:
        self.park = park
        self.net = thevenin_network(park)
        self.delivery_branch = delivery_branch(park)
        nb = self.net.n_bus
        if adm is None or adm.ybus.shape[0] != nb:
            adm = build_admittance(self.net)
        self.adm = adm
        self.slack = self.net.grid_bus
        self.pq = np.flatnonzero(np.arange(nb) != self.slack)  # every bus but the slack, in order
        self.form = VoltageForm.bus_injections(self.adm.ybus)
        # Jacobian triplets: rows P(pq), Q(pq); columns theta(pq), |V|(pq)
        npq = self.pq.size
        row_pos = np.full(nb, -1)
        row_pos[self.pq] = np.arange(npq)
        rows, buses, _, _ = self.form.jacobian_triplets(np.ones(nb), np.zeros(nb))
        keep = (row_pos[rows] >= 0) & (row_pos[buses] >= 0)
        r, c = row_pos[rows[keep]], row_pos[buses[keep]]
        self._keep = keep
        self._pattern = Pattern.from_triplets(
            np.concatenate([r, r, r + npq, r + npq]),
            np.concatenate([c, c + npq, c, c + npq]),
            (2 * npq, 2 * npq),
        )

    def jacobian(self, vm: FloatArray, va: FloatArray) -> sp.csr_matrix:
        """d[P; Q](pq) / d[theta; |V|](pq)."""
        _, _, d_th, d_vm = self.form.jacobian_triplets(vm, va)
        d_th, d_vm = d_th[self._keep], d_vm[self._keep]
        return self._pattern.matrix(np.concatenate([d_th.real, d_vm.real, d_th.imag, d_vm.imag]))

    def solve(
        self,
        s_spec_pu: ComplexArray,
        *,
        v0: ComplexArray | None = None,
        tol_pu: float = 1e-12,
        max_iter: int = 30,
    ) -> PowerFlowResult:
        """Solve with net bus injections ``s_spec_pu`` [pu, generation positive]; see
        :func:`solve_power_flow`."""
        park, pq, slack = self.park, self.pq, self.slack
        nb = self.net.n_bus
        s_spec_pu = _padded(np.asarray(s_spec_pu, dtype=complex), nb)
        v = np.ones(nb, dtype=complex) if v0 is None else _padded(np.array(v0, dtype=complex), nb)
        v[slack] = park.grid_v_pu * np.exp(1j * park.grid_theta_rad)
        va, vm = np.angle(v), np.abs(v)

        def mismatch() -> FloatArray:
            ds = self.form.value(vm, va) - s_spec_pu
            return np.concatenate([ds[pq].real, ds[pq].imag])

        f = mismatch()
        norm = float(np.max(np.abs(f))) if f.size else 0.0
        it = 0
        while norm > tol_pu and it < max_iter:
            it += 1
            try:
                dx = spla.spsolve(self.jacobian(vm, va).tocsc(), -f)
            except RuntimeError:
                break
            if not np.all(np.isfinite(dx)):
                break
            va[pq] += dx[: pq.size]
            vm[pq] += dx[pq.size :]
            f = mismatch()
            norm = float(np.max(np.abs(f)))
            if not np.isfinite(norm):
                break
        v = vm * np.exp(1j * va)
        return PowerFlowResult(
            converged=bool(norm <= tol_pu),
            iterations=it,
            max_mismatch_pu=norm,
            v_pu=vm,
            theta_rad=va,
            s_bus_pu=self.form.value(vm, va),
            flows=branch_flows(self.adm, v),
            grid_bus=slack,
            delivery_branch=self.delivery_branch,
        )


def _padded(a: ComplexArray, n: int) -> ComplexArray:
    """``a`` (one entry per bus of the park file) with the Thevenin source's entry appended
    (0 injection; its voltage is the slack's and is overwritten)."""
    if a.shape[0] == n:
        return a
    if a.shape[0] == n - 1:
        return np.append(a, 0.0 + 0.0j)
    raise ValueError(f"expected {n - 1} or {n} bus values, got {a.shape[0]}")


def solve_power_flow(
    park: Park,
    s_spec_pu: ComplexArray,
    *,
    adm: Admittance | None = None,
    v0: ComplexArray | None = None,
    tol_pu: float = 1e-12,
    max_iter: int = 30,
) -> PowerFlowResult:
    """Newton-Raphson power flow of ``park`` with net bus injections ``s_spec_pu``.

    Parameters
    ----------
    park : Park
        The network; its grid bus is the slack at ``grid_v_pu``, ``grid_theta_rad``.
    s_spec_pu : array of complex, shape (n_bus,)
        Specified net injection of every bus [pu on park.s_mva]; the slack entry is ignored
        (with a Thevenin grid, the source's entry may be left out).
    adm : Admittance, optional
        Precomputed admittance matrices.
    v0 : array of complex, optional
        Initial voltages (flat start by default).
    tol_pu : float
        Convergence when the largest |P| or |Q| mismatch is below this [pu].
    max_iter : int
        Newton iterations at most.
    """
    return PowerFlowModel(park, adm).solve(s_spec_pu, v0=v0, tol_pu=tol_pu, max_iter=max_iter)


# ---- many power flows of one park at once (the sweep's verification, docs/verdict.md "Checks
# in batches"). The Newton steps of every case are those of PowerFlowModel.solve: the same
# mismatch, the same Jacobian entries, the same stopping rule per case; only the linear solves
# are done together (one batched dense LU for small parks, a batched static-order sparse LU above).

#: batched dense LU (numpy) for Newton systems up to this size, a batched sparse LU with a static
#: elimination order above (windcli/core/static_lu.py). Measured, one thread, 1024 cases: the
#: paper park (22 unknowns) 4.4 us per case dense, 4.1 us sparse; 40 turbines (162 unknowns)
#: 29 us sparse, ~250 us SuperLU per block (batched or not), dense n^3 more still
DENSE_NEWTON_MAX = 64
#: a Newton step of the static-order LU (no pivoting) is kept when its residual
#: |J dx + f| is below this fraction of |J| |dx| + |f| (round-off); otherwise that case is
#: solved again by SuperLU with pivoting, as PowerFlowModel.solve does
STATIC_LU_RESIDUAL = 1e-11


@dataclass(frozen=True)
class BatchPowerFlowResult:
    """Many power flows of one park (one row per case): what :class:`PowerFlowResult` says of
    each, without the branch flows. ``s_bus_pu`` is each bus's net injection (cases, n_bus)."""

    converged: npt.NDArray[np.bool_]
    iterations: npt.NDArray[np.int64]
    max_mismatch_pu: FloatArray
    v_pu: FloatArray
    theta_rad: FloatArray
    s_bus_pu: ComplexArray
    #: P + jQ delivered to the grid at the PCC per case [pu] (:attr:`PowerFlowResult.delivered_pu`)
    delivered_pu: ComplexArray


def solve_power_flow_batch(
    model: PowerFlowModel,
    s_spec_pu: ComplexArray,
    *,
    v0: ComplexArray | None = None,
    tol_pu: float = 1e-12,
    max_iter: int = 30,
) -> BatchPowerFlowResult:
    """Newton-Raphson power flows of one park for many injections at once.

    Parameters
    ----------
    model : PowerFlowModel
        The park's power-flow model (its Jacobian pattern is shared by every case).
    s_spec_pu : array of complex, shape (cases, n_bus)
        Net injection of every bus per case [pu], as :meth:`PowerFlowModel.solve` takes it.
    v0 : array of complex, shape (cases, n_bus), optional
        Initial voltages per case (flat start by default).
    tol_pu, max_iter : float, int
        As :meth:`PowerFlowModel.solve`, applied to each case.

    Each case is what ``model.solve(s_spec_pu[k], v0=v0[k])`` gives, to rounding (the LU
    differs, not the equations): each case takes the Newton steps :meth:`PowerFlowModel.solve`
    takes for it and stops where that stops (converged, iteration limit, singular Jacobian,
    non-finite step or mismatch); the cases still running share one linear solve per iteration
    (batched dense LU up to :data:`DENSE_NEWTON_MAX` unknowns, the static-order sparse LU of
    windcli/core/static_lu.py above). A case whose shared solve fails, is not finite or (no
    pivoting) is not solved to round-off is solved alone with the serial ``spsolve``, as
    :meth:`PowerFlowModel.solve` solves it.
    """
    park, pq, slack = model.park, model.pq, model.slack
    nb = model.net.n_bus
    s_spec = np.atleast_2d(np.asarray(s_spec_pu, dtype=complex))
    if s_spec.shape[1] == nb - 1:
        s_spec = np.concatenate([s_spec, np.zeros((s_spec.shape[0], 1))], axis=1)
    n_case = s_spec.shape[0]
    if v0 is None:
        v = np.ones((n_case, nb), dtype=complex)
    else:
        v = np.array(np.atleast_2d(v0), dtype=complex)
        if v.shape[1] == nb - 1:
            v = np.concatenate([v, np.zeros((n_case, 1))], axis=1)
    v[:, slack] = park.grid_v_pu * np.exp(1j * park.grid_theta_rad)
    va, vm = np.angle(v), np.abs(v)
    npq = pq.size

    terms = np.empty((n_case, model.form.a.size), dtype=complex)  # at each case's last point

    def mismatch(idx: npt.NDArray[np.int64]) -> FloatArray:
        t = terms_batch(model.form, vm[idx], va[idx])
        terms[idx] = t
        ds = model.form.value(vm[idx], va[idx], t) - s_spec[idx]
        return np.concatenate([ds[:, pq].real, ds[:, pq].imag], axis=1)

    everyone = np.arange(n_case)
    f = mismatch(everyone)
    norm = np.max(np.abs(f), axis=1) if f.shape[1] else np.zeros(n_case)
    it = np.zeros(n_case, dtype=np.int64)
    live = (norm > tol_pu) & (it < max_iter)
    while np.any(live):
        idx = np.flatnonzero(live)
        it[idx] += 1
        dx, ok = _newton_steps(model, vm[idx], va[idx], f[idx], terms[idx])
        live[idx[~ok]] = False  # the serial loop breaks: this case keeps its last point
        good = idx[ok]
        dx = dx[ok]
        va[good[:, None], pq[None, :]] += dx[:, :npq]
        vm[good[:, None], pq[None, :]] += dx[:, npq:]
        f[good] = mismatch(good)
        norm[good] = np.max(np.abs(f[good]), axis=1)
        live[good] = np.isfinite(norm[good]) & (norm[good] > tol_pu) & (it[good] < max_iter)
    s_bus = model.form.value(vm, va)
    if model.delivery_branch is not None:
        k = model.delivery_branch
        v = vm * np.exp(1j * va)
        delivered = (model.adm.cf[k] @ v.T).ravel() * np.conj((model.adm.yf[k] @ v.T).ravel())
    else:
        delivered = -s_bus[:, slack]
    return BatchPowerFlowResult(
        converged=norm <= tol_pu,
        iterations=it,
        max_mismatch_pu=norm,
        v_pu=vm,
        theta_rad=va,
        s_bus_pu=s_bus,
        delivered_pu=np.asarray(delivered, dtype=complex),
    )


def _newton_steps(
    model: PowerFlowModel, vm: FloatArray, va: FloatArray, f: FloatArray, t: ComplexArray
) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
    """The Newton step J dx = -f of every case (rows), and whether each one was found (a
    singular Jacobian or a non-finite step ends that case, as in the serial solve); ``t``: the
    form's terms at (vm, va), which the mismatch f was computed from."""
    n_case, dim = f.shape
    d_th, d_vm = model.form.jacobian_values(vm, va, t)
    keep = model._keep
    d_th, d_vm = d_th[:, keep], d_vm[:, keep]
    values = np.concatenate([d_th.real, d_vm.real, d_th.imag, d_vm.imag], axis=1)
    pattern = model._pattern
    data = np.ascontiguousarray((_sums(model)[0] @ values.T).T)  # pattern.data(values)
    dx: FloatArray | None = None
    try:
        if dim <= DENSE_NEWTON_MAX:
            rows = np.repeat(np.arange(dim), np.diff(pattern.indptr))
            dense = np.zeros((n_case, dim * dim))
            dense[:, rows * dim + pattern.indices] = data
            step = np.linalg.solve(dense.reshape(n_case, dim, dim), -f[:, :, None])
            dx = np.asarray(step[:, :, 0], dtype=np.float64)
        else:
            lu = _static_lu(model)
            dx = lu.solve(lu.factor(data), -f)
    except (RuntimeError, np.linalg.LinAlgError):
        dx = None
    if dx is None:
        dx = np.full((n_case, dim), np.nan)
    ok = np.all(np.isfinite(dx), axis=1)
    if dim > DENSE_NEWTON_MAX:  # no pivoting: keep only the steps solved to round-off
        sums = _sums(model)[1]
        with np.errstate(invalid="ignore", over="ignore"):
            jdx = np.asarray((sums @ (data * dx[:, pattern.indices]).T).T)
            scale = np.asarray((sums @ np.abs(data).T).T).max(axis=1) * np.abs(dx).max(axis=1)
            resid = np.abs(jdx + f).max(axis=1)
            ok &= resid <= STATIC_LU_RESIDUAL * (scale + np.abs(f).max(axis=1))
    for k in np.flatnonzero(~ok):  # alone, exactly as PowerFlowModel.solve does it
        try:
            dx[k] = spla.spsolve(model.jacobian(vm[k], va[k]).tocsc(), -f[k])
        except RuntimeError:
            continue
        ok[k] = bool(np.all(np.isfinite(dx[k])))
    return dx, ok


_STATIC_LU: weakref.WeakKeyDictionary[PowerFlowModel, StaticLU] = weakref.WeakKeyDictionary()
_SUMS: weakref.WeakKeyDictionary[PowerFlowModel, tuple[sp.csr_matrix, sp.csr_matrix]] = (
    weakref.WeakKeyDictionary()
)


def _sums(model: PowerFlowModel) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Two 0/1 matrices of the model's Jacobian pattern, built once per model: (nnz,
    n_triplets), whose product with triplet values sums each slot's in triplet order from +0
    (``pattern.data``, bin_sums of the slots, bit for bit), and (dim, nnz), which sums each
    row's data in order (bin_sums of the rows): as VoltageForm.row_sums, a product with 1.0 is
    exact, so the same sums; for many cases at a fraction of bincount's cost."""
    sums = _SUMS.get(model)
    if sums is None:
        p = model._pattern
        n_trip, dim = p.slot.size, p.shape[0]
        rows = np.repeat(np.arange(dim), np.diff(p.indptr))
        slots = sp.csr_matrix((np.ones(n_trip), (p.slot, np.arange(n_trip))), (p.nnz, n_trip))
        row_sums = sp.csr_matrix((np.ones(p.nnz), (rows, np.arange(p.nnz))), (dim, p.nnz))
        sums = _SUMS[model] = (slots, row_sums)
    return sums


def _static_lu(model: PowerFlowModel) -> StaticLU:
    """The static-order LU of the model's Jacobian pattern (built once per model)."""
    lu = _STATIC_LU.get(model)
    if lu is None:
        p = model._pattern
        rows = np.repeat(np.arange(p.shape[0]), np.diff(p.indptr))
        lu = StaticLU(rows, p.indices, p.shape[0])
        _STATIC_LU[model] = lu
    return lu
