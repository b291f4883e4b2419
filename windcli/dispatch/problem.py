"""The paper's dispatch problem, eqs. (1)-(9), as a generic sparse NLP.

Variables (all per unit on the park's ``s_mva``)::

    x = [theta (non-grid buses) | V (non-grid buses) | P_inj (turbines) | Q_inj (turbines)
         | P_d | Q_d | L (line branches)]

* ``P_d``, ``Q_d``: what the park delivers to the grid at the grid bus (the paper's Pd, Qd).
* ``L_k``: active loss of line branch k, P_from + P_to (the paper's P_out_i - P_S_{i-1}, i.e. the
  active power entering a line section minus the power leaving it).

Objective, eq. (1)::

    f = p1 (P_d - P_total)^2 + p2 (Q_d - Q_total)^2 + p3 sum_k L_k^2

Equalities (2)-(5), the load flow equations written as bus power balances (Kundur [9])::

    Re S_i(V, theta) - sum_{turbines at i} P_inj = 0     every non-grid bus i     (2), (4)
    Im S_i(V, theta) - sum_{turbines at i} Q_inj = 0                              (3), (5)
    P_d + Re S_grid(V, theta) = 0,  Q_d + Im S_grid(V, theta) = 0    (delivered = -injection)
    L_k - Re(S_from,k + S_to,k)(V, theta) = 0        line branches k

Bounds: (6) Pmin_i <= P_inj_i <= Po_i, (7) Q limits, (8) V limits on every non-grid bus,
(9) angle limits.

Departures from the paper, said here and in docs/paper-deviations.md: the paper writes the
branch flows of its one radial feeder explicitly; we use the bus-injection form, which is the same
equations for a radial park and also covers several feeders and meshed networks. The loss and
delivered-power terms are auxiliary variables with defining equalities, so that the objective is
a separable quadratic (its Hessian is diagonal) and the network non-linearity sits in the
constraints only. The grid bus voltage is fixed (infinite bus), so (8)-(9) apply to the others.

Multipliers (sign convention of :mod:`windcli.optimize.nlp`): the power-balance multiplier of bus
i is d f*/d(extra withdrawal at i) in objective-pu per pu, i.e. each bus's marginal value of power.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from windcli.network.derivatives import d2sbr_dv2, d2sbus_dv2, dsbr_dv, dsbus_dv
from windcli.network.park import Park
from windcli.network.powerflow import solve_power_flow
from windcli.network.ybus import build_admittance

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Weights:
    """Weight factors p1, p2, p3 of eq. (1)."""

    p1: float
    p2: float
    p3: float

    @classmethod
    def case(cls, name: str) -> Weights:
        """The paper's cases: a = (1, 0.5, 0), b = (1, 0.5, 0.5) (sec. II-A)."""
        return {"a": cls(1.0, 0.5, 0.0), "b": cls(1.0, 0.5, 0.5)}[name]

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.p1, self.p2, self.p3)


@dataclass(frozen=True)
class Request:
    """The system operator's request at the grid connection [MW, MVAr]."""

    p_mw: float
    q_mvar: float


@dataclass(frozen=True)
class Layout:
    """Index ranges of the variable vector."""

    n_bus_free: int
    n_turbine: int
    n_line: int

    @property
    def va(self) -> slice:
        return slice(0, self.n_bus_free)

    @property
    def vm(self) -> slice:
        return slice(self.n_bus_free, 2 * self.n_bus_free)

    @property
    def pg(self) -> slice:
        o = 2 * self.n_bus_free
        return slice(o, o + self.n_turbine)

    @property
    def qg(self) -> slice:
        o = 2 * self.n_bus_free + self.n_turbine
        return slice(o, o + self.n_turbine)

    @property
    def pd(self) -> int:
        return 2 * self.n_bus_free + 2 * self.n_turbine

    @property
    def qd(self) -> int:
        return self.pd + 1

    @property
    def loss(self) -> slice:
        return slice(self.pd + 2, self.pd + 2 + self.n_line)

    @property
    def n(self) -> int:
        return self.pd + 2 + self.n_line


class DispatchProblem:
    """Eqs. (1)-(9) for ``park``; implements :class:`~windcli.optimize.nlp.NonlinearProgram`.

    Parameters
    ----------
    park : Park
    request : Request
        P_total [MW] and Q_total [MVAr] asked at the grid connection.
    weights : Weights
        p1, p2, p3 of eq. (1).
    p_max_mw : array, shape (n_turbine,)
        Available power Po of each turbine [MW], eq. (6).
    p_min_mw : array, shape (n_turbine,)
        Minimum deloaded power Pmin of each turbine [MW], eq. (6).
    """

    def __init__(
        self,
        park: Park,
        request: Request,
        weights: Weights,
        p_max_mw: FloatArray,
        p_min_mw: FloatArray,
    ) -> None:
        self.park = park
        self.request = request
        self.weights = weights
        base = park.s_mva
        self.p_total_pu = request.p_mw / base
        self.q_total_pu = request.q_mvar / base
        self.p_max_pu = np.asarray(p_max_mw, dtype=float) / base
        self.p_min_pu = np.asarray(p_min_mw, dtype=float) / base
        self.adm = build_admittance(park)
        nb = park.n_bus
        self.slack = park.grid_bus
        self.free = np.setdiff1d(np.arange(nb), [self.slack])
        self.order = np.r_[self.free, self.slack]  # row order of the balance equations
        self.lines = np.flatnonzero(park.branch_is_line)
        self.layout = Layout(self.free.size, park.n_turbine, self.lines.size)
        ng = park.n_turbine
        # turbine -> bus incidence, rows in balance-equation order (the grid row is empty)
        pos = np.empty(nb, dtype=np.int64)
        pos[self.order] = np.arange(nb)
        self.cg = sp.csr_matrix(
            (np.ones(ng), (pos[park.turbine_bus], np.arange(ng))), shape=(nb, ng)
        )
        e_grid = sp.csr_matrix(([1.0], ([nb - 1], [0])), shape=(nb, 1))
        self._e_grid = e_grid
        self.v_slack = park.grid_v_pu * np.exp(1j * park.grid_theta_rad)
        lay = self.layout
        lo = np.full(lay.n, -np.inf)
        hi = np.full(lay.n, np.inf)
        lo[lay.va], hi[lay.va] = park.theta_min_rad, park.theta_max_rad  # (9)
        lo[lay.vm], hi[lay.vm] = park.v_min_pu, park.v_max_pu  # (8)
        lo[lay.pg], hi[lay.pg] = self.p_min_pu, self.p_max_pu  # (6)
        lo[lay.qg], hi[lay.qg] = park.turbine_q_min_pu, park.turbine_q_max_pu  # (7)
        self._lo, self._hi = lo, hi
        hdiag = np.zeros(lay.n)
        hdiag[lay.pd] = 2.0 * weights.p1
        hdiag[lay.qd] = 2.0 * weights.p2
        hdiag[lay.loss] = 2.0 * weights.p3
        self._obj_hess_diag = hdiag

    # ---- NonlinearProgram protocol
    @property
    def n(self) -> int:
        return self.layout.n

    @property
    def m_eq(self) -> int:
        return 2 * self.park.n_bus + self.lines.size

    @property
    def m_ineq(self) -> int:
        return 0

    @property
    def x_lower(self) -> FloatArray:
        return self._lo

    @property
    def x_upper(self) -> FloatArray:
        return self._hi

    def voltage(self, x: FloatArray) -> npt.NDArray[np.complex128]:
        """Complex bus voltages of ``x`` (grid bus fixed)."""
        lay = self.layout
        v = np.empty(self.park.n_bus, dtype=complex)
        v[self.free] = x[lay.vm] * np.exp(1j * x[lay.va])
        v[self.slack] = self.v_slack
        return v

    def initial_point(self) -> FloatArray:
        """Turbines mid-range in P and Q, network state from the power flow at that point."""
        lay = self.layout
        x = np.zeros(lay.n)
        pg = 0.5 * (self.p_min_pu + self.p_max_pu)
        qg = 0.5 * (self.park.turbine_q_min_pu + self.park.turbine_q_max_pu)
        return self.state_from_injections(pg, qg, x)

    def state_from_injections(
        self, pg: FloatArray, qg: FloatArray, x: FloatArray | None = None
    ) -> FloatArray:
        """A point of the equalities (2)-(5) with turbine injections ``pg``, ``qg`` [pu]."""
        lay = self.layout
        x = np.zeros(lay.n) if x is None else x.copy()
        x[lay.pg], x[lay.qg] = pg, qg
        s_spec = np.zeros(self.park.n_bus, dtype=complex)
        np.add.at(s_spec, self.park.turbine_bus, pg + 1j * qg)
        pf = solve_power_flow(self.park, s_spec, adm=self.adm)
        if pf.converged:
            x[lay.va] = pf.theta_rad[self.free]
            x[lay.vm] = pf.v_pu[self.free]
        else:  # flat start
            x[lay.va] = 0.0
            x[lay.vm] = 1.0
        v = self.voltage(x)
        s = v * np.conj(self.adm.ybus @ v)
        x[lay.pd] = -s[self.slack].real
        x[lay.qd] = -s[self.slack].imag
        x[lay.loss] = self._line_losses(v)
        return x

    def _line_losses(self, v: npt.NDArray[np.complex128]) -> FloatArray:
        a = self.adm
        s_f = (a.cf @ v) * np.conj(a.yf @ v)
        s_t = (a.ct @ v) * np.conj(a.yt @ v)
        return np.asarray((s_f + s_t).real[self.lines])

    def objective(self, x: FloatArray) -> float:
        """Eq. (1) [pu^2]."""
        lay, w = self.layout, self.weights
        dp = x[lay.pd] - self.p_total_pu
        dq = x[lay.qd] - self.q_total_pu
        loss = x[lay.loss]
        return float(w.p1 * dp**2 + w.p2 * dq**2 + w.p3 * loss @ loss)

    def gradient(self, x: FloatArray) -> FloatArray:
        lay, w = self.layout, self.weights
        g = np.zeros(lay.n)
        g[lay.pd] = 2.0 * w.p1 * (x[lay.pd] - self.p_total_pu)
        g[lay.qd] = 2.0 * w.p2 * (x[lay.qd] - self.q_total_pu)
        g[lay.loss] = 2.0 * w.p3 * x[lay.loss]
        return g

    def eq_constraints(self, x: FloatArray) -> FloatArray:
        """Power balances (2)-(5), delivered-power and line-loss definitions."""
        lay = self.layout
        v = self.voltage(x)
        s = (v * np.conj(self.adm.ybus @ v))[self.order]
        gp = s.real - self.cg @ x[lay.pg]
        gq = s.imag - self.cg @ x[lay.qg]
        gp[-1] += x[lay.pd]
        gq[-1] += x[lay.qd]
        gl = x[lay.loss] - self._line_losses(v)
        return np.concatenate([gp, gq, gl])

    def eq_jacobian(self, x: FloatArray) -> sp.csr_matrix:
        a = self.adm
        v = self.voltage(x)
        ds_dva, ds_dvm = dsbus_dv(a.ybus, v)
        dsa = ds_dva[self.order][:, self.free]
        dsm = ds_dvm[self.order][:, self.free]
        dfa, dfm, _ = dsbr_dv(a.yf, a.cf, v)
        dta, dtm, _ = dsbr_dv(a.yt, a.ct, v)
        dla = (dfa + dta)[self.lines][:, self.free].real
        dlm = (dfm + dtm)[self.lines][:, self.free].real
        nb, ng, nl = self.park.n_bus, self.park.n_turbine, self.lines.size
        e = self._e_grid
        eye_l = sp.identity(nl, format="csr") if nl else None
        jac = sp.bmat(
            [
                [dsa.real, dsm.real, -self.cg, None, e, None, None],
                [dsa.imag, dsm.imag, None, -self.cg, None, e, None],
                [-dla, -dlm, None, None, None, None, eye_l],
            ],
            format="csr",
        ) if nl else sp.bmat(
            [
                [dsa.real, dsm.real, -self.cg, None, e, None],
                [dsa.imag, dsm.imag, None, -self.cg, None, e],
            ],
            format="csr",
        )
        assert jac.shape == (2 * nb + nl, self.layout.n), (jac.shape, ng)
        return jac

    def ineq_constraints(self, x: FloatArray) -> FloatArray:
        return np.zeros(0)

    def ineq_jacobian(self, x: FloatArray) -> sp.csr_matrix:
        return sp.csr_matrix((0, self.layout.n))

    def lagrangian_hessian(
        self, x: FloatArray, obj_factor: float, lam_eq: FloatArray, lam_ineq: FloatArray
    ) -> sp.csr_matrix:
        a = self.adm
        nb = self.park.n_bus
        v = self.voltage(x)
        lam_p = np.empty(nb)
        lam_q = np.empty(nb)
        lam_p[self.order] = lam_eq[:nb]
        lam_q[self.order] = lam_eq[nb : 2 * nb]
        lam_br = np.zeros(self.park.n_branch)
        lam_br[self.lines] = lam_eq[2 * nb :]
        paa, pav, pva, pvv = d2sbus_dv2(a.ybus, v, lam_p)
        qaa, qav, qva, qvv = d2sbus_dv2(a.ybus, v, lam_q)
        faa, fav, fva, fvv = d2sbr_dv2(a.cf, a.yf, v, lam_br)
        taa, tav, tva, tvv = d2sbr_dv2(a.ct, a.yt, v, lam_br)
        haa = paa.real + qaa.imag - (faa + taa).real
        hav = pav.real + qav.imag - (fav + tav).real
        hva = pva.real + qva.imag - (fva + tva).real
        hvv = pvv.real + qvv.imag - (fvv + tvv).real
        fr = self.free
        h_net = sp.bmat(
            [[haa[fr][:, fr], hav[fr][:, fr]], [hva[fr][:, fr], hvv[fr][:, fr]]], format="csr"
        )
        n_rest = self.layout.n - h_net.shape[0]
        h_obj = sp.diags_array(obj_factor * self._obj_hess_diag[-n_rest:], format="csr")
        return sp.block_diag([h_net, h_obj], format="csr")  # type: ignore[no-any-return]
