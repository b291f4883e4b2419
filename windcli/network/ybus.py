"""Admittance matrices of the park network (the pi branch model of MATPOWER's makeYbus).

A branch from bus f to bus t has series admittance y_s = 1/(r + jx), total charging b and an
off-nominal ratio tap = t e^{j shift} at the from end:

    I_f = (y_s + jb/2)/|tap|^2 V_f - y_s/conj(tap) V_t
    I_t = -y_s/tap V_f + (y_s + jb/2) V_t

The paper gives only series impedances (Table I) and pure transformer reactances, so b = 0 and
tap = 1 on the paper park; they are kept for general parks.

Shunt terms of eqs. (2)-(3) beyond the paper's (issue 20; docs/park-format.md): a transformer's
no-load (core) losses as a magnetising conductance g = no_load_kw / (1e3 s_mva), half at each end
of its pi model beside the charging (jb/2 becomes (g + jb)/2: pandapower's ``pfe_kw`` with
``trafo_model="pi"``), and the ``[[shunt]]`` reactors and capacitors in service as a bus shunt
G + jB on the diagonal of Y-bus (MATPOWER's bus Gs, Bs). Without them Y-bus is as before, bit for
bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from windcli.network.park import Park


@dataclass(frozen=True)
class Admittance:
    """Sparse admittance matrices [pu]: ``ybus`` (n_bus x n_bus), ``yf``/``yt`` (n_branch x
    n_bus: branch current at the from/to end), ``cf``/``ct`` (branch-bus incidence)."""

    ybus: sp.csr_matrix
    yf: sp.csr_matrix
    yt: sp.csr_matrix
    cf: sp.csr_matrix
    ct: sp.csr_matrix
    #: the four entries of each branch's 2x2 admittance (from-from, from-to, to-from, to-to)
    #: [pu], shape (n_branch,): what yf and yt hold, as plain arrays
    y_ff: npt.NDArray[np.complex128]
    y_ft: npt.NDArray[np.complex128]
    y_tf: npt.NDArray[np.complex128]
    y_tt: npt.NDArray[np.complex128]


def build_admittance(park: Park) -> Admittance:
    """Y-bus and branch admittance matrices of ``park``."""
    nb, nl = park.n_bus, park.n_branch
    # the park loader bounds |r + jx| >= MIN_IMPEDANCE_PU (windcli/network/park.py), so this
    # division is finite for every park read from a file
    ys = 1.0 / (park.branch_r_pu + 1j * park.branch_x_pu)
    tap = park.branch_tap * np.exp(1j * park.branch_shift_rad)
    ytt = ys + 0.5j * park.branch_b_pu
    if park.branch_no_load_kw is not None:  # a Thevenin network appends Z_th last: g = 0 there
        g = np.zeros(nl)
        g[: park.branch_no_load_kw.size] = park.branch_no_load_kw / (1e3 * park.s_mva)
        ytt = ytt + 0.5 * g
    yff = ytt / (tap * np.conj(tap))
    yft = -ys / np.conj(tap)
    ytf = -ys / tap
    rows = np.arange(nl)
    f, t = park.branch_from, park.branch_to
    cf = sp.csr_matrix((np.ones(nl), (rows, f)), shape=(nl, nb))
    ct = sp.csr_matrix((np.ones(nl), (rows, t)), shape=(nl, nb))
    yf = sp.csr_matrix((np.r_[yff, yft], (np.r_[rows, rows], np.r_[f, t])), shape=(nl, nb))
    yt = sp.csr_matrix((np.r_[ytf, ytt], (np.r_[rows, rows], np.r_[f, t])), shape=(nl, nb))
    ybus = sp.csr_matrix(cf.T @ yf + ct.T @ yt)
    if park.n_shunt:  # the [[shunt]] steps in service, on the diagonal (every bus has one)
        y_sh = park.bus_shunt_pu()
        ybus = sp.csr_matrix(ybus + sp.diags(y_sh, format="csr"))
    return Admittance(ybus=ybus, yf=yf, yt=yt, cf=cf, ct=ct, y_ff=yff, y_ft=yft, y_tf=ytf, y_tt=ytt)
