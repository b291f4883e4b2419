"""The voltage forms' independent reference (test-only): first and second derivatives of bus
injections and branch flows in polar coordinates.

Vectorised sparse forms after R. D. Zimmerman, "AC Power Flows, Generalized OPF Costs and their
Derivatives using Complex Matrix Notation", MATPOWER Technical Note 2 (2010) [TN2]; the names
follow MATPOWER's dSbus_dV, d2Sbus_dV2, dSbr_dV, d2Sbr_dV2. ``v`` is the complex bus voltage;
derivatives are taken with respect to the angle ``va`` [rad] and magnitude ``vm`` [pu].
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from windcli.core.types import ComplexArray, FloatArray


def _diag(x: npt.ArrayLike) -> sp.csr_matrix:
    return sp.csr_matrix(sp.diags_array(np.asarray(x), format="csr"))


def dsbus_dv(ybus: sp.csr_matrix, v: ComplexArray) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """dS/dVa and dS/dVm of the bus injections S = V conj(Ybus V) [TN2, eqs. (70)-(71)]."""
    ibus = ybus @ v
    dv = _diag(v)
    dvn = _diag(v / np.abs(v))
    di = _diag(ibus)
    ds_dvm = dv @ (ybus @ dvn).conj() + di.conj() @ dvn
    ds_dva = 1j * dv @ (di - ybus @ dv).conj()
    return sp.csr_matrix(ds_dva), sp.csr_matrix(ds_dvm)


def d2sbus_dv2(
    ybus: sp.csr_matrix, v: ComplexArray, lam: FloatArray
) -> tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix, sp.csr_matrix]:
    """Second derivatives of lam^T S (complex) [TN2, eqs. (89)-(92)]: (aa, av, va, vv)."""
    ibus = ybus @ v
    dlam = _diag(lam)
    dv = _diag(v)
    a = _diag(lam * v)
    b = ybus @ dv
    c = a @ b.conj()
    d = ybus.conj().T @ dv
    e = dv.conj() @ (d @ dlam - _diag(d @ lam))
    f = c - a @ _diag(ibus.conj())
    g = _diag(1.0 / np.abs(v))
    gaa = e + f
    gva = 1j * g @ (e - f)
    gav = gva.T
    gvv = g @ (c + c.T) @ g
    return sp.csr_matrix(gaa), sp.csr_matrix(gav), sp.csr_matrix(gva), sp.csr_matrix(gvv)


def dsbr_dv(
    ybr: sp.csr_matrix, cbr: sp.csr_matrix, v: ComplexArray
) -> tuple[sp.csr_matrix, sp.csr_matrix, ComplexArray]:
    """dS/dVa, dS/dVm and S of the branch-end flows S = (Cbr V) conj(Ybr V) [TN2, (77)-(78)]."""
    ibr = ybr @ v
    vbr = cbr @ v
    dv = _diag(v)
    dvn = _diag(v / np.abs(v))
    dibr = _diag(ibr)
    dvbr = _diag(vbr)
    ds_dva = 1j * (dibr.conj() @ cbr @ dv - dvbr @ (ybr @ dv).conj())
    ds_dvm = dvbr @ (ybr @ dvn).conj() + dibr.conj() @ cbr @ dvn
    return sp.csr_matrix(ds_dva), sp.csr_matrix(ds_dvm), vbr * ibr.conj()


def d2sbr_dv2(
    cbr: sp.csr_matrix, ybr: sp.csr_matrix, v: ComplexArray, lam: FloatArray
) -> tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix, sp.csr_matrix]:
    """Second derivatives of lam^T S_br (complex) [TN2, eqs. (93)-(96)]: (aa, av, va, vv)."""
    dlam = _diag(lam)
    dv = _diag(v)
    a = ybr.conj().T @ dlam @ cbr
    b = dv.conj() @ a @ dv
    d = _diag((a @ v) * v.conj())
    e = _diag((a.T @ v.conj()) * v)
    f = b + b.T
    g = _diag(1.0 / np.abs(v))
    haa = f - d - e
    hva = 1j * g @ (b - b.T - d + e)
    hav = hva.T
    hvv = g @ f @ g
    return sp.csr_matrix(haa), sp.csr_matrix(hav), sp.csr_matrix(hva), sp.csr_matrix(hvv)
