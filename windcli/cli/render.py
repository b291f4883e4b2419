"""All terminal output: rich tables on stdout, warnings and errors on stderr."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from rich.console import Console
from rich.markup import escape
from rich.table import Table

if TYPE_CHECKING:
    from windcli.dispatch.result import DispatchResult
    from windcli.optimize.ipm import IterationRecord
    from windcli.studies import Table2Result


def _console(stderr: bool = False) -> Console:
    probe = Console(stderr=stderr)
    # a pipe or file gets a fixed, wide layout instead of rich's 80-column guess
    width = None if probe.is_terminal else 132
    return Console(stderr=stderr, highlight=False, width=width)


out = _console()
err = _console(stderr=True)


def dispatch_table(r: DispatchResult) -> Table:
    """A table shaped like the paper's Table II, for one dispatch."""
    w = r.weights
    t = Table(
        title=(
            f"Dispatch of park '{r.park_name}' ({r.solver}): request {r.request.p_mw:.4f} MW, "
            f"{r.request.q_mvar:.4f} MVAr; weights p = ({w.p1:g}, {w.p2:g}, {w.p3:g})"
        ),
        title_justify="left",
    )
    for col, just in [
        ("Turbine", "left"),
        ("Bus", "left"),
        ("P (MW)", "right"),
        ("Q (MVAr)", "right"),
        ("V (pu)", "right"),
        ("Pmin..Po (MW)", "right"),
        ("Qmin..Qmax (MVAr)", "right"),
        ("Binding", "left"),
    ]:
        t.add_column(col, justify=just)  # type: ignore[arg-type]
    marks = r.binding()
    for i, name in enumerate(r.turbine_names):
        t.add_row(
            name,
            r.turbine_buses[i],
            f"{r.p_mw[i]:.4f}",
            f"{r.q_mvar[i]:.4f}",
            f"{r.v_pu[i]:.4f}",
            f"{r.p_min_mw[i]:.4f}..{r.p_max_mw[i]:.4f}",
            f"{r.q_min_mvar[i]:.3f}..{r.q_max_mvar[i]:.3f}",
            marks[i],
        )
    t.add_section()
    t.add_row("Total injected", "", f"{r.injected_p_mw:.4f}", f"{r.injected_q_mvar:.4f}")
    t.add_row("Delivered to the grid", "", f"{r.pcc_p_mw:.4f}", f"{r.pcc_q_mvar:.4f}")
    t.add_row("Losses (injected - delivered)", "", f"{r.losses_kw:.3f} kW", "", "", "", "", "")
    return t


def dispatch_summary(r: DispatchResult) -> str:
    res = r.residuals
    return (
        f"status {r.status.value}; objective (1) = {r.objective:.6e} pu^2 "
        f"(P term {r.objective_terms[0]:.3e}, Q term {r.objective_terms[1]:.3e}, "
        f"loss term {r.objective_terms[2]:.3e}); line losses {r.line_losses_kw:.3f} kW\n"
        f"{r.iterations} iterations; build {1e3 * r.build_time_s:.1f} ms, "
        f"solve {1e3 * r.solve_time_s:.1f} ms; residuals: feasibility {res.feasibility:.1e}, "
        f"stationarity {res.stationarity:.1e}, complementarity {res.complementarity:.1e} "
        f"(relative); power-flow check of the PCC {r.power_flow_mismatch_pu:.1e} pu"
    )


def failure_report(r: DispatchResult) -> str:
    res = r.residuals
    return (
        f"error: the {r.solver} solver did not converge: {r.status.value}: {r.message} "
        f"after {r.iterations} iterations; final residuals: feasibility {res.feasibility:.2e}, "
        f"stationarity {res.stationarity:.2e}, complementarity {res.complementarity:.2e} "
        f"(relative; primal {res.primal_abs:.2e} pu). No set-points are reported."
    )


def iteration_table(history: Sequence[IterationRecord]) -> Table:
    t = Table(title="Interior point iterations", title_justify="left")
    for col in [
        "it",
        "objective",
        "inf_pr",
        "inf_du",
        "mu",
        "sigma",
        "alpha_pr",
        "alpha_du",
        "delta_w",
        "ls",
    ]:
        t.add_column(col, justify="right")
    for h in history:
        t.add_row(
            str(h.iteration),
            f"{h.objective:.8e}",
            f"{h.primal_infeasibility:.1e}",
            f"{h.dual_infeasibility:.1e}",
            f"{h.complementarity:.1e}",
            f"{h.sigma:.1e}",
            f"{h.alpha_primal:.3f}",
            f"{h.alpha_dual:.3f}",
            f"{h.delta_w:.1e}",
            str(h.backtracks),
        )
    return t


def table2(result: Table2Result) -> Table:
    """Table II beside the paper's numbers, with deviations and footnotes."""
    from windcli.studies import loss_decrease_kw, readings_rows, table2_rows

    t = Table(title=result.title, title_justify="left", caption_justify="left")
    for col, just in [
        ("case", "left"),
        ("quantity", "left"),
        ("bus", "left"),
        ("paper", "right"),
        ("windcli", "right"),
        ("windcli - paper", "right"),
    ]:
        t.add_column(col, justify=just)  # type: ignore[arg-type]
    last = None
    for r in table2_rows(result):
        if last is not None and r["case"] != last:
            t.add_section()
        last = r["case"]
        fmt = ".4e" if "objective" in r["quantity"] else ".4f"
        t.add_row(
            r["case"],
            escape(r["quantity"]),
            r["bus"],
            f"{r['paper']:{fmt}}",
            f"{r['windcli']:{fmt}}",
            f"{r['deviation']:+{fmt}}",
        )
    paper_dec, ours_dec = loss_decrease_kw(result)
    notes = [f"Loss decrease a -> b: paper {paper_dec:.2f} kW, windcli {ours_dec:.2f} kW.", ""]
    notes.append("Readings of Table I (delivered P MW, Q MVAr):")
    for r in readings_rows(result):
        notes.append(
            f"  {r['park']:<16} case {r['case']}: Table II {r['paper_delivered_p_mw']:.4f}, "
            f"{r['paper_delivered_q_mvar']:.4f} | paper injections on our model "
            f"{r['model_at_paper_injections_p_mw']:.4f}, "
            f"{r['model_at_paper_injections_q_mvar']:.4f} | windcli "
            f"{r['windcli_delivered_p_mw']:.4f}, {r['windcli_delivered_q_mvar']:.4f}"
        )
    notes.append("")
    notes += [f"({m}) {text}" for m, text in result.footnotes]
    t.caption = escape("\n".join(notes))
    return t
