"""Shunt post-processing of a dispatch, sec. II-A of the paper.

Where a turbine bus has a switched shunt bank (capacitive or inductive), part of the reactive
injection Q_inj the optimiser asked of that bus can come from the bank. With the optimiser's bus
voltages V, the number of connected steps n is the largest with

    |V^2 y_sh| <= |Q_inj| and V^2 y_sh of the same sign as Q_inj,  y_sh = n * b_step * sign

and the generator then produces Q_i = Q_inj_i - V_i^2 y_sh_i. The paper asks for the condition;
taking the largest n (the most the bank can give without reversing the generator's Q) is our
choice (docs/turbine.md). Since Q_i has the sign of Q_inj and a smaller magnitude, it stays inside
the generator's limits (7) whenever Q_inj does.

Sign convention: generation positive; a capacitive step at 1 pu injects ``b_step`` MVAr.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt

from windcli.core.errors import InputError
from windcli.core.types import FloatArray, IntArray

T = TypeVar("T")


@dataclass(frozen=True)
class ShuntPlan:
    """Per turbine (park order): steps connected, shunt and generator reactive power [MVAr]."""

    turbine_names: tuple[str, ...]
    v_pu: FloatArray
    q_inj_mvar: FloatArray
    steps_available: IntArray
    step_mvar: FloatArray
    kind: tuple[str, ...]
    steps: IntArray
    q_shunt_mvar: FloatArray
    q_generator_mvar: FloatArray

    def rows(self) -> list[dict[str, Any]]:
        return [
            {
                "name": self.turbine_names[i],
                "kind": self.kind[i],
                "step_mvar": float(self.step_mvar[i]),
                "steps_available": int(self.steps_available[i]),
                "steps": int(self.steps[i]),
                "v_pu": float(self.v_pu[i]),
                "q_inj_mvar": float(self.q_inj_mvar[i]),
                "q_shunt_mvar": float(self.q_shunt_mvar[i]),
                "q_generator_mvar": float(self.q_generator_mvar[i]),
            }
            for i in range(len(self.turbine_names))
        ]


def select_shunt_steps(
    q_inj_mvar: npt.ArrayLike,
    v_pu: npt.ArrayLike,
    step_mvar: npt.ArrayLike,
    steps_available: npt.ArrayLike,
    sign: npt.ArrayLike,
) -> tuple[IntArray, FloatArray, FloatArray]:
    """Steps n, shunt Q = V^2 y_sh and generator Q = Q_inj - V^2 y_sh, sec. II-A (vectorised).

    Parameters
    ----------
    q_inj_mvar : array_like
        Reactive injection at each turbine bus from the dispatch, generation positive. [MVAr]
    v_pu : array_like
        Bus voltage magnitude from the dispatch. [pu]
    step_mvar : array_like
        Reactive power of one step at 1 pu, > 0 where a bank exists. [MVAr]
    steps_available : array_like
        Number of steps of the bank (0: no bank). [-]
    sign : array_like
        +1 capacitive, -1 inductive. [-]
    """
    q = np.asarray(q_inj_mvar, dtype=float)
    v2 = np.asarray(v_pu, dtype=float) ** 2
    b = np.asarray(step_mvar, dtype=float)
    n_max = np.asarray(steps_available, dtype=np.int64)
    sgn = np.asarray(sign, dtype=float)
    per_step = v2 * b  # |V^2 y_sh| of one step
    usable = (n_max > 0) & (per_step > 0) & (sgn * q > 0)  # same sign as Q_inj
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(usable, np.abs(q) / np.where(per_step > 0, per_step, 1.0), 0.0)
    n = np.minimum(np.floor(ratio), n_max).astype(np.int64)
    n = np.where(n * per_step > np.abs(q), n - 1, n)  # keep |V^2 y_sh| <= |Q_inj| after round-off
    n = np.maximum(n, 0)
    q_sh = sgn * n * per_step  # V^2 y_sh [MVAr]
    q_gen = q - q_sh  # Q_i = Q_inj_i - V_i^2 y_sh_i, sec. II-A
    return n, q_sh, q_gen


def plan_shunts(park: Any, result: Any) -> ShuntPlan:
    """Post-process a :class:`~windcli.dispatch.result.DispatchResult` on ``park``'s banks."""
    if not park.has_shunts:
        raise InputError(
            park.source,
            "[[turbine]] shunt_step_mvar/shunt_steps",
            None,
            "a shunt bank at one turbine bus at least (docs/park-format.md)",
        )
    n, q_sh, q_gen = select_shunt_steps(
        result.q_mvar,
        result.v_pu,
        park.turbine_shunt_step_mvar,
        park.turbine_shunt_steps,
        park.turbine_shunt_sign,
    )
    kinds = tuple(
        {1.0: "capacitive", -1.0: "inductive"}.get(float(s), "none")
        for s in park.turbine_shunt_sign
    )
    return ShuntPlan(
        turbine_names=tuple(result.turbine_names),
        v_pu=np.asarray(result.v_pu, dtype=float),
        q_inj_mvar=np.asarray(result.q_mvar, dtype=float),
        steps_available=np.asarray(park.turbine_shunt_steps),
        step_mvar=np.asarray(park.turbine_shunt_step_mvar),
        kind=kinds,
        steps=n,
        q_shunt_mvar=q_sh,
        q_generator_mvar=q_gen,
    )


def charging_mvar(park: Any) -> float:
    """The reactive power the branches' charging generates at 1 pu voltage [MVAr]: the pi
    model's b/2 at each end (b/2 / |tap|^2 at the from end; windcli/network/ybus.py)."""
    tap2 = np.asarray(park.branch_tap, dtype=float) ** 2
    b = np.asarray(park.branch_b_pu, dtype=float)
    return float(np.sum(0.5 * b * (1.0 / tap2 + 1.0)) * park.s_mva)


def shunt_mvar(park: Any, *, switched: bool | None = None, all_steps: bool = False) -> float:
    """The ``[[shunt]]`` banks' reactive power at 1 pu [MVAr], generation positive (reactors
    negative): the steps in service, or every step (``all_steps``); ``switched`` True / False
    takes only the switched / fixed banks, None both."""
    if not park.n_shunt:
        return 0.0
    sel = np.ones(park.n_shunt, dtype=bool)
    if switched is not None:
        sel = park.shunt_switched == switched
    steps = park.shunt_steps if all_steps else park.shunt_steps_on
    return float(np.sum((park.shunt_sign * steps * park.shunt_step_mvar)[sel]))


def reactive_reason(problem: Any, outcome: str) -> str:
    """Why a Q request is not met where the turbines' Q limits (7) and the park's shunts are
    what stops it (the verdict's Q reason, issue 20): for Q over the request, the charging of
    the branches against what the turbines and reactors can absorb; for Q short, what the
    turbines and capacitors can give. Figures at 1 pu voltage [MVAr]; ``outcome`` "over" or
    "short"."""
    park = problem.park
    base = park.s_mva
    charging = charging_mvar(park)
    banks = shunt_mvar(park)
    q_lo = float(np.sum(problem.q_min_pu) * base)
    q_hi = float(np.sum(problem.q_max_pu) * base)
    no_q = (problem.q_min_pu == 0.0) & (problem.q_max_pu == 0.0) & (problem.p_max_pu == 0.0)
    n_no_q = int(np.count_nonzero(no_q))
    stopped = f", {n_no_q} of them stopped with no Q at standstill" if n_no_q else ""
    network = []  # only what the park has: charging, shunts, switched steps out of service
    if charging:
        network.append(f"the branches' charging gives {charging + 0.0:.4g} MVAr at 1 pu")
    if park.n_shunt:
        network.append(f"the shunts in service {banks + 0.0:+.4g} MVAr")
        spare = shunt_mvar(park, switched=True, all_steps=True) - shunt_mvar(park, switched=True)
        if spare:
            network.append(f"switched banks out of service {spare + 0.0:+.4g} MVAr")
    rest = "; " + ", ".join(network) if network else ""
    if outcome == "over":
        return f"the turbines absorb at most {-q_lo + 0.0:.4g} MVAr{stopped}{rest}"
    return f"the turbines give at most {q_hi + 0.0:.4g} MVAr{stopped}{rest}"


#: rounds of switching and dispatching again (:func:`switch_banks`): each round moves the steps
#: by what the last answer's Q deviation asks; the deviation is nearly linear in the steps
#: (V^2 b_step each), so one round usually settles it and a second confirms
SWITCHING_ROUNDS = 4


def switched_steps(park: Any, result: Any) -> IntArray:
    """The switched ``[[shunt]]`` banks' steps in service after ``result`` (a dispatch of
    ``park`` with its steps in service): each bank, in file order, moves by the whole steps
    nearest to what removes the remaining Q deviation at the PCC (delivered - requested), at
    its bus voltage (V^2 b_step per step), within 0..steps. The fixed banks keep theirs.

    A departure (issue 20): the paper's shunts are the turbine banks of sec. II-A, post-processed
    after the dispatch; these banks at any bus change the network the dispatch sees (Y-bus), so
    their steps are chosen between dispatches (:func:`switch_banks`), not inside the NLP (its
    variables stay continuous)."""
    steps_on = np.array(park.shunt_steps_on, dtype=np.int64)
    if not park.n_shunt or result.verdict is None or not np.isfinite(result.shortfall_q_mvar):
        return steps_on
    want = -float(result.shortfall_q_mvar)  # the Q the banks should add at the PCC [MVAr]
    v_bus = np.asarray(result.bus_v_pu, dtype=float)[park.shunt_bus]
    per_step = park.shunt_sign * park.shunt_step_mvar * v_bus**2  # [MVAr], generation positive
    for j in np.flatnonzero(park.shunt_switched):
        move = int(np.rint(want / per_step[j]))
        new = int(np.clip(steps_on[j] + move, 0, park.shunt_steps[j]))
        want -= (new - steps_on[j]) * per_step[j]
        steps_on[j] = new
    return steps_on


def switch_banks(
    park: Any,
    solve: Callable[[Any], T],
    result_of: Callable[[T], Any],
    first: T | None = None,
) -> tuple[Any, T, list[dict[str, int]]]:
    """Dispatch ``park`` (``solve(park)``, or ``first`` where it is already dispatched;
    ``result_of`` its DispatchResult), switch its switched banks by :func:`switched_steps` and
    dispatch again until the request is met or the steps settle (at most
    :data:`SWITCHING_ROUNDS` rounds): the park with the steps chosen, its dispatch, and each
    round's steps by bank name. Without switched banks: one dispatch, no rounds."""
    import dataclasses

    done = solve(park) if first is None else first
    rounds: list[dict[str, int]] = []
    if park.shunt_switched is None or not np.any(park.shunt_switched):
        return park, done, rounds
    for _ in range(SWITCHING_ROUNDS):
        result = result_of(done)
        if not result.success or result.request_met:
            break
        steps = switched_steps(park, result)
        if np.array_equal(steps, park.shunt_steps_on):
            break
        park = dataclasses.replace(park, shunt_steps_on=steps)
        done = solve(park)
        rounds.append(dict(zip(park.shunt_names, steps.tolist(), strict=True)))
    return park, done, rounds
