"""Newton-Raphson AC power flow in polar coordinates with a sparse Jacobian.

The grid bus is the slack (infinite bus: V and angle fixed); every other bus is a PQ bus whose
net injection S_spec = P + jQ [pu, generation positive] is given. Mismatch:

    F(theta, V) = S(V) - S_spec,   S = V conj(Ybus V)     (the "well-known load flow equations"
                                                          the paper cites from Kundur [9])

solved for the angles and magnitudes of all non-slack buses (Kundur, sec. 6.4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from windcli.network.derivatives import dsbus_dv
from windcli.network.park import Park
from windcli.network.ybus import Admittance, build_admittance

FloatArray = npt.NDArray[np.float64]
ComplexArray = npt.NDArray[np.complex128]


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

    @property
    def delivered_pu(self) -> complex:
        """P + jQ delivered by the park to the grid at the grid bus [pu]."""
        return complex(-self.s_bus_pu[self.grid_bus])


def branch_flows(adm: Admittance, v: ComplexArray) -> BranchFlows:
    """Power entering each branch at both ends for bus voltages ``v``."""
    return BranchFlows(
        s_from_pu=(adm.cf @ v) * np.conj(adm.yf @ v),
        s_to_pu=(adm.ct @ v) * np.conj(adm.yt @ v),
    )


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
        Specified net injection of every bus [pu on park.s_mva]; the slack entry is ignored.
    adm : Admittance, optional
        Precomputed admittance matrices.
    v0 : array of complex, optional
        Initial voltages (flat start by default).
    tol_pu : float
        Convergence when the largest |P| or |Q| mismatch is below this [pu].
    """
    adm = build_admittance(park) if adm is None else adm
    nb = park.n_bus
    slack = park.grid_bus
    pq = np.setdiff1d(np.arange(nb), [slack])
    if v0 is None:
        v = np.ones(nb, dtype=complex)
    else:
        v = np.array(v0, dtype=complex)
    v[slack] = park.grid_v_pu * np.exp(1j * park.grid_theta_rad)
    va, vm = np.angle(v), np.abs(v)

    def mismatch(v: ComplexArray) -> FloatArray:
        ds = v * np.conj(adm.ybus @ v) - s_spec_pu
        return np.r_[ds[pq].real, ds[pq].imag]

    f = mismatch(v)
    norm = float(np.max(np.abs(f))) if f.size else 0.0
    it = 0
    while norm > tol_pu and it < max_iter:
        it += 1
        ds_dva, ds_dvm = dsbus_dv(adm.ybus, v)
        j11 = ds_dva[pq][:, pq].real
        j12 = ds_dvm[pq][:, pq].real
        j21 = ds_dva[pq][:, pq].imag
        j22 = ds_dvm[pq][:, pq].imag
        jac = sp.bmat([[j11, j12], [j21, j22]], format="csc")
        dx = spla.spsolve(jac, -f)
        if not np.all(np.isfinite(dx)):
            break
        va[pq] += dx[: pq.size]
        vm[pq] += dx[pq.size :]
        v = vm * np.exp(1j * va)
        f = mismatch(v)
        norm = float(np.max(np.abs(f)))
        if not np.isfinite(norm):
            break
    s_bus = v * np.conj(adm.ybus @ v)
    return PowerFlowResult(
        converged=bool(norm <= tol_pu),
        iterations=it,
        max_mismatch_pu=norm,
        v_pu=np.abs(v),
        theta_rad=np.angle(v),
        s_bus_pu=s_bus,
        flows=branch_flows(adm, v),
        grid_bus=slack,
    )
