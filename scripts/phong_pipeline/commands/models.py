"""`phong-approx models`: the command, its plots and its printout, over :mod:`phong_pipeline.study.analysis`.

The paper's claims recomputed and every method's error and cost are computed in ``analysis``
(eq. (2) to (5) there); this module draws them (``--plots``) and prints or dumps them (``--json``).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
from phong_approx.core import models

from ..cli import UsageError
from ..study.analysis import PLOT_NS, claims, error_curve, method_table, poly, x_edge

# --- plots -------------------------------------------------------------------------------------

def write_plots(out_dir: Path) -> list[Path]:
    """Fig. 1 and Fig. 2 of the paper redrawn at n = 10, and every method's error against x."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    n = 10.0
    g_deg = np.linspace(0.0, 70.0, 1401)
    x = n * np.log2(np.cos(np.radians(g_deg)))
    f1, f2 = models.PAPER_F1, models.PAPER_F2

    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.plot(g_deg, np.exp2(x), "k", lw=2, label="cos^n γ")
    ax.plot(g_deg, poly(f1, x), "C0--", lw=1, alpha=0.6)
    ax.plot(g_deg, poly(f2, x), "C1--", lw=1, alpha=0.6)
    m1 = x >= models.PAPER_SWITCH
    m2 = (x < models.PAPER_SWITCH) & (x >= models.PAPER_CUTOFF)
    ax.plot(g_deg[m1], poly(f1, x[m1]), "C0", lw=1.5, label="f1 (on [−2, 0])")
    ax.plot(g_deg[m2], poly(f2, x[m2]), "C1", lw=1.5, label="f2 (on [−8, −2])")
    for xv, lab in ((models.PAPER_SWITCH, "x = −2"), (models.PAPER_CUTOFF, "x = −8"),
                    (float(x_edge(n)), "epicentre edge")):
        gv = math.degrees(math.acos(2.0 ** (xv / n)))
        ax.axvline(gv, color="0.6", lw=0.8, ls=":")
        ax.text(gv, 0.95, " " + lab, fontsize=8, color="0.4", rotation=90, va="top")
    ax.set_xlabel("γ (degrees)")
    ax.set_ylabel("value")
    ax.set_ylim(-0.05, 1.05)
    ax.set_title("Fig. 1 redrawn: cos^n γ, f1, f2 at n = 10")
    ax.legend()
    fig.tight_layout()
    p = out_dir / "fig1_paper_n10.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    written.append(p)

    fig, ax = plt.subplots(figsize=(7, 4.5))
    gmax = math.degrees(math.acos(2.0 ** (models.PAPER_SWITCH / n)))
    g2 = np.linspace(0.0, gmax, 1001)
    x2 = n * np.log2(np.cos(np.radians(g2)))
    err = np.exp2(x2) - poly(f1, x2)
    ax.plot(g2, err, "C0")
    i = int(np.argmax(np.abs(err)))
    ax.plot(g2[i], err[i], "ko")
    ax.annotate(f"max |Δ| = {abs(err[i]):.4f}", (g2[i], err[i]), textcoords="offset points", xytext=(8, 8))
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.set_xlabel("γ (degrees)")
    ax.set_ylabel("cos^n γ − f1")
    ax.set_title("Fig. 2 redrawn: error of f1 on [−2, 0], n = 10")
    fig.tight_layout()
    p = out_dir / "fig2_f1_error_n10.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    written.append(p)

    xs = np.linspace(-12.0, 0.0, 4801)
    for n in PLOT_NS:
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 8), sharex=True)
        for mid in models.METHODS:
            if mid == "exact":
                continue
            e = error_curve(mid, xs, n)
            a1.plot(xs, e, lw=1.2, label=mid)
            a2.semilogy(xs, np.maximum(np.abs(e), 1e-7), lw=1.2, label=mid)
        a1.axhline(0.0, color="0.6", lw=0.8)
        a1.set_ylim(-0.12, 0.12)
        a1.set_ylabel("method − cos^n γ")
        a1.set_title(f"Error of every method against x = n·log2 cos γ, n = {n:g}")
        a1.legend(fontsize=8, ncol=2)
        a2.set_ylabel("|error| (log)")
        a2.set_ylim(1e-6, 0.3)
        a2.set_xlabel("x")
        fig.tight_layout()
        p = out_dir / f"errors_n{int(n)}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        written.append(p)
    return written


# --- command -----------------------------------------------------------------------------------

def add_arguments(p):
    p.add_argument("--json", action="store_true", help="print the claims and the method table as JSON")
    p.add_argument("--plots", metavar="DIR", help="also write the figures (PNG) into DIR")


def main(args) -> int:
    plot_dir = None
    if args.plots is not None:
        plot_dir = Path(args.plots)
        if plot_dir.exists() and not plot_dir.is_dir():
            raise UsageError(f"--plots {args.plots}: exists and is not a directory")
        try:
            plot_dir.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise UsageError(f"--plots {args.plots}: cannot create the directory ({e.strerror})") from None
    result = {"claims": claims(), "methods": method_table()}
    written = write_plots(plot_dir) if plot_dir is not None else []
    if args.json:
        print(json.dumps(result, indent=2, ensure_ascii=False))
    else:
        _print_human(result)
        for p in written:
            print(f"wrote {p}")
    return 0


def _fmt(v) -> str:
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, float):
        return f"{v:.5g}"
    if isinstance(v, dict):
        return ", ".join(f"{k} {_fmt(x)}" for k, x in v.items())
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def _cost(ops: dict) -> str:
    return " ".join(f"{k}×{v}" for k, v in ops.items() if v)


METHOD_COLUMNS = ("method", "max |error|", "rel. (epicentre)", "operations", "div", "angle")
CLAIM_COLUMNS = ("#", "claim", "paper", "recomputed", "holds")
METHODS_TITLE = "Every method: max error over all x ≤ 0, max relative error on the epicentre, cost"
CLAIMS_TITLE = "The paper's claims, recomputed (notes below)"


def method_rows(result: dict) -> list[tuple[str, ...]]:
    return [(m["id"], f"{m['max_abs_error']:.4g}", f"{100 * m['max_rel_error_epicentre']:.3g}%", _cost(m["ops"]),
             "yes" if m["division"] else "no", "yes" if m["angle"] else "no") for m in result["methods"]]


def claim_rows(result: dict) -> list[tuple[str, ...]]:
    return [(str(i), c["id"], _fmt(c["paper"]), _fmt(c["recomputed"]), "yes" if c["holds"] else "no")
            for i, c in enumerate(result["claims"], 1)]


def _print_human(result: dict, file=None) -> None:
    """The method table first, then the claims, then their notes.

    On a terminal through rich; piped or redirected as plain text (:func:`plain_table`), nothing
    cut or wrapped, whatever the width (rich would cut cells to 80 columns).
    """
    f = file or sys.stdout
    notes = [(f"{i}. {c['id']}", c["note"]) for i, c in enumerate(result["claims"], 1)]
    if not f.isatty():
        f.write(f"{METHODS_TITLE}\n{plain_table(METHOD_COLUMNS, method_rows(result), right={1, 2})}\n\n")
        f.write(f"{CLAIMS_TITLE}\n{plain_table(CLAIM_COLUMNS, claim_rows(result), right={0})}\n\n")
        f.write("".join(f"{head}: {note}\n" for head, note in notes))
        return
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    con = Console(file=f)
    t = Table(title=METHODS_TITLE)
    for i, c in enumerate(METHOD_COLUMNS):
        t.add_column(c, justify="right" if i in (1, 2) else "left", no_wrap=c != "operations")
    for row in method_rows(result):
        t.add_row(*map(escape, row))
    con.print(t)
    con.print()
    t = Table(title=CLAIMS_TITLE)
    for i, c in enumerate(CLAIM_COLUMNS):
        t.add_column(c, justify="right" if i == 0 else "left", no_wrap=c in ("claim", "holds"))
    for row in claim_rows(result):
        t.add_row(*map(escape, row[:4]), "[green]yes[/]" if row[4] == "yes" else "[red]no[/]")
    con.print(t)
    for head, note in notes:
        con.print(f"[bold]{escape(head)}[/]: {escape(note)}", highlight=False)


def plain_table(headers, rows, right=frozenset()) -> str:
    """Columns padded to their widest cell, two spaces apart; ``right``: indices aligned right."""
    cells = [tuple(headers), *(tuple(r) for r in rows)]
    widths = [max(len(row[i]) for row in cells) for i in range(len(headers))]

    def line(row):
        cells = (c.rjust(w) if i in right else c.ljust(w) for i, (c, w) in enumerate(zip(row, widths, strict=True)))
        return "  ".join(cells).rstrip()

    return "\n".join([line(cells[0]), "  ".join("-" * w for w in widths), *map(line, cells[1:])])
