"""``armguard report``: ``reports/index.html`` (self-contained) and ``reports/README.md``.

Reads ``results.json`` and ``traces/`` (from ``armguard bench``) and, when present,
``fmu.json`` (from ``armguard demo``). Every number on the page comes from those files.
"""
from __future__ import annotations

import base64
import html
import json
import math
from pathlib import Path

import numpy as np

from guard.params import GuardParams

from .figures import _plt, save

__all__ = ["build_report", "headline_rows", "load_results"]

ORDER = ("interval", "sampled", "qp", "qp-direct", "cbf", "braking", "viability", "none")
COLS = (("max_violation_rad", "max violation [rad]", "{:.3g}"),
        ("violation_steps", "violating steps", "{:d}"),
        ("excess_rms_rad", "excess RMS [rad]", "{:.3g}"),
        ("torque_saturated_steps", "saturated steps", "{:d}"),
        ("interventions", "interventions", "{:d}"),
        ("fallbacks", "fallbacks", "{:d}"),
        ("chatter", "torque flips/s", "{:.1f}"),
        ("decide_us_p50", "decision p50 [µs]", "{:.1f}"),
        ("decide_us_p99", "decision p99 [µs]", "{:.1f}"),
        ("step_us_p50", "step p50 [µs]", "{:.1f}"),
        ("step_us_p99", "step p99 [µs]", "{:.1f}"),
        ("step_us_max", "step max [µs]", "{:.0f}"))


def load_results(out: Path) -> list[dict]:
    p = out / "results.json"
    if not p.exists():
        raise FileNotFoundError(f"{p} missing: run `armguard bench` first")
    recs = json.loads(p.read_text())
    for r in recs:
        for k, *_ in COLS:
            if k not in r:
                raise ValueError(f"{p}: record {r.get('scenario')}/{r.get('guard')} lacks {k!r}")
    return recs


def _fmt(v, f):
    if isinstance(v, float) and math.isnan(v):
        return "–"
    try:
        return f.format(v)
    except (ValueError, TypeError):
        return str(v)


def _sort_guards(gs):
    return sorted(gs, key=lambda g: (ORDER.index(g) if g in ORDER else 99, g))


def headline_rows(recs, scenario, dt=1e-3):
    rows = [r for r in recs if r["scenario"] == scenario and abs(r["dt"] - dt) < 1e-12
            and not r.get("variant") and r.get("via", "python") == "python"]
    by = {r["guard"]: r for r in rows}
    return [by[g] for g in _sort_guards(by)]


def _table_md(rows, extra=()):
    head = ["guard", *[c[1] for c in COLS], *[e[0] for e in extra]]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r["guard"] + (f" ({r['variant']})" if r.get("variant") else "")]
        cells += [_fmt(r[k], f) for k, _, f in COLS]
        cells += [e[1](r) for e in extra]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _table_html(rows, extra=()):
    head = ["guard", *[c[1] for c in COLS], *[e[0] for e in extra]]
    out = ["<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>"]
    for r in rows:
        bad = r["max_violation_rad"] > 0
        cells = [html.escape(r["guard"] + (f" ({r['variant']})" if r.get("variant") else ""))]
        cells += [_fmt(r[k], f) for k, _, f in COLS]
        cells += [html.escape(e[1](r)) for e in extra]
        cls = ' class="bad"' if bad else ""
        out.append(f"<tr{cls}>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def _ratio_extra(rows):
    ref = {r["guard"]: r for r in rows}
    g = ref.get("interval")
    if g is None:
        return ()
    return (("decision p99 vs interval",
             lambda r: f"{r['decide_us_p99'] / g['decide_us_p99']:.2g}×"),
            ("step p99 vs interval", lambda r: f"{r['step_us_p99'] / g['step_us_p99']:.2g}×"))


def _traces(out: Path, scenario):
    d = {}
    for f in sorted((out / "traces").glob(f"{scenario}__*.npz")):
        d[f.stem.split("__", 1)[1]] = dict(np.load(f))
    return {g: d[g] for g in _sort_guards(d)}


def _fig_paper(out, figdir, scenario):
    """Paper Figs 4–6 for every guard on one scenario, from the saved (downsampled) traces."""
    from types import SimpleNamespace

    from .figures import fig_paper
    from .scenarios import get_scenario

    tr = {g: SimpleNamespace(**d) for g, d in _traces(out, scenario).items()}
    if not tr:
        return []
    return [Path(p) for p in fig_paper(tr, get_scenario(scenario, 1e-3), str(figdir / scenario))]


def _fig_phase(figdir, kp=400.0):
    """Paper Figs 1–2: critically damped portrait with python-control, the stopping ray."""
    import control

    from guard.gains import closed_loop

    plt = _plt()
    cl = closed_loop(kp)
    fig, ax = plt.subplots(figsize=(6, 5))
    # gridtype/gridspec set the streamline seeds; the state is (e, ė).
    control.phase_plane_plot(cl.sys, [-1, 1, -30, 30], ax=ax, plot_separatrices=True,
                             suppress_warnings=True)
    e = np.linspace(-1, 1, 10)
    ax.plot(e, -cl.kv / 2 * e, "r-", lw=2, label=f"ray ė = −(kv/2) e (a1a2), kv = {cl.kv:g}")
    k2 = 2 * 3.0 / 0.3
    ax.plot(e[e >= 0], -k2 / 2 * e[e >= 0], "m--", lw=1.5, label="a stopping ray po, k = 2v/e")
    ax.set_xlim(-1, 1)
    ax.set_ylim(-30, 30)
    ax.set_xlabel("e = q_o − q [rad]")
    ax.set_ylabel("ė [rad/s]")
    ax.set_title(f"Critically damped closed loop (ζ = {cl.zeta[0]:.3f}, ωn = {cl.wn[0]:g} rad/s)")
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    p = figdir / "phase_portrait.png"
    save(fig, p)
    return p


def _fig_valid_zone(figdir):
    """Paper Fig 3 in spirit: the valid zone the interval certificate proves vs sampling."""
    from guard.params import PAPER_ARM, Limits

    from .phase import valid_zone

    plt = _plt()
    cases = (("paper-low limits (1.0, 0.3) N·m", Limits(tau_max=(1.0, 0.3))),
             ("weak joint 2 (2.5, 0.08) N·m", Limits(tau_max=(2.5, 0.08))))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6))
    counts = []
    for ax, (title, lim) in zip(axes, cases):
        z = valid_zone(PAPER_ARM, lim, q2=0.93, v2=-0.35 if "weak" in title else 0.0, n_e=45, n_v=45)
        cls = np.zeros(z.interval.shape)
        cls[z.truth] = 1                         # valid, not proven
        cls[z.interval] = 2                      # proven by intervals
        cls[z.sampled & ~z.truth] = 3            # sampling accepts an infeasible stop
        from matplotlib.colors import ListedColormap
        cmap = ListedColormap(["#dddddd", "#9ecae1", "#31a354", "#de2d26"])
        ax.pcolormesh(z.e, z.v, cls, cmap=cmap, vmin=-0.5, vmax=3.5, shading="nearest")
        ax.set_xlabel("distance e to the stopping target [rad]")
        ax.set_ylabel("speed toward it [rad/s]")
        ax.set_title(title, fontsize=9)
        counts.append((title, int(z.interval.sum()), int(z.truth.sum()), int((z.sampled & ~z.truth).sum()),
                       int((z.interval & ~z.truth).sum()), z.interval.size))
    import matplotlib.patches as mp
    fig.legend(handles=[mp.Patch(color="#31a354", label="certified (interval)"),
                        mp.Patch(color="#9ecae1", label="valid, not certified"),
                        mp.Patch(color="#de2d26", label="accepted by 5-point sampling, infeasible"),
                        mp.Patch(color="#dddddd", label="infeasible")], loc="lower center", ncol=4, fontsize=8)
    fig.suptitle("Valid zone of joint 1 (joint 2 at q2 = 0.93 rad): certificate vs sampling vs dense truth")
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    p = figdir / "valid_zone.png"
    save(fig, p)
    return p, counts


def _fig_certified_region(figdir):
    """The robust guard's certified region on the paper arm vs the declared uncertainty."""
    from guard.params import PAPER_ARM, PAPER_HIGH, PAPER_LOW

    from .figures import fig_certified_region
    from .phase import certified_region

    us = (0.0, 0.05, 0.1, 0.15, 0.2)
    regions = {f"paper arm, τ_max = {lim.tau_max} N·m": certified_region(
        PAPER_ARM, lim, us, n_e=40, n_v=40, e_max=0.6) for lim in (PAPER_HIGH, PAPER_LOW)}
    p = figdir / "certified_region.png"
    save(fig_certified_region(regions), p)
    return p, regions


def _fig_tradeoff(figdir, recs):
    plt = _plt()
    rows = [r for r in recs if abs(r["dt"] - 1e-3) < 1e-12 and not r.get("variant")]
    fig, ax = plt.subplots(figsize=(7, 5))
    for g in _sort_guards({r["guard"] for r in rows}):
        rr = [r for r in rows if r["guard"] == g]
        x = [max(r["excess_rms_rad"], 1e-7) for r in rr]
        y = [max(r["max_violation_rad"], 1e-9) for r in rr]
        ax.scatter(x, y, label=g, s=28, marker="o" if g == "interval" else "x")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.axhline(1e-9, color="k", lw=0.6)
    ax.text(1.2e-7, 1.3e-9, "zero violation (plotted at 1e-9)", fontsize=7)
    ax.set_xlabel("excess RMS tracking error [rad] (floored at 1e-7)")
    ax.set_ylabel("max limit violation [rad]")
    ax.set_title("Safety vs tracking, every scenario at δt = 1 ms")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    fig.tight_layout()
    p = figdir / "tradeoff.png"
    save(fig, p)
    return p


def _fig_latency(figdir, out):
    plt = _plt()
    data = {}
    for sc in ("paper-high", "paper-low"):
        for g, d in _traces(out, sc).items():
            dec = d["decide_us"] if "decide_us" in d else np.full_like(d["step_us"], np.nan)
            data.setdefault(g, []).append((d["step_us"], dec))
    if not data:
        return None
    gs = _sort_guards(data)
    fig, ax = plt.subplots(figsize=(9, 4.8))
    for k, (label, colour) in enumerate((("whole step() call", "tab:blue"),
                                         ("decision alone (kernel / solver)", "tab:orange"))):
        vals = [np.concatenate([x[k] for x in data[g]]) for g in gs]
        vals = [v[np.isfinite(v)] if np.isfinite(v).any() else np.array([np.nan]) for v in vals]
        pos = np.arange(1, len(gs) + 1) + (k - 0.5) * 0.35
        bp = ax.boxplot(vals, positions=pos, widths=0.3, whis=(1, 99), showfliers=False,
                        patch_artist=True)
        for b in bp["boxes"]:
            b.set_facecolor(colour)
            b.set_alpha(0.5)
        ax.plot([], [], color=colour, lw=8, alpha=0.5, label=label)
    ax.set_xticks(range(1, len(gs) + 1), gs, rotation=20)
    ax.set_yscale("log")
    ax.set_ylabel("per-step time [µs] (box: quartiles, whiskers: p1–p99)")
    ax.set_title("Per-step time, paper-high + paper-low at 1 ms, one run, same timed path")
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    p = figdir / "latency.png"
    save(fig, p)
    return p


def _fig_dt(figdir, recs):
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    for col, sc in enumerate(("paper-high", "paper-low")):
        rows = [r for r in recs if r["scenario"] == sc and not r.get("variant")]
        for g in _sort_guards({r["guard"] for r in rows}):
            rr = sorted([r for r in rows if r["guard"] == g], key=lambda r: r["dt"])
            if len(rr) < 2:
                continue
            dts = [r["dt"] * 1e3 for r in rr]
            axes[0, col].plot(dts, [max(r["max_violation_rad"], 1e-9) for r in rr], "o-", label=g)
            axes[1, col].plot(dts, [max(r["excess_rms_rad"], 1e-7) for r in rr], "o-", label=g)
        axes[0, col].set_title(sc)
        for ax in axes[:, col]:
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.grid(alpha=0.3, which="both")
        axes[1, col].set_xlabel("δt [ms]")
    axes[0, 0].set_ylabel("max violation [rad] (0 at 1e-9)")
    axes[1, 0].set_ylabel("excess RMS [rad]")
    for ax in axes[0]:
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.suptitle("Control-period sweep")
    fig.tight_layout()
    p = figdir / "dt_sweep.png"
    save(fig, p)
    return p


def _fig_weights(figdir, recs):
    rows = [r for r in recs if r.get("variant", "").startswith("w=")]
    if not rows:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for sc in sorted({r["scenario"] for r in rows}):
        rr = sorted([r for r in rows if r["scenario"] == sc], key=lambda r: float(r["variant"][2:]))
        w = [float(r["variant"][2:]) for r in rr]
        ax.plot(w, [max(r["max_violation_rad"], 1e-9) for r in rr], "o-", label=f"{sc}: max violation")
        ax.plot(w, [max(r["excess_rms_rad"], 1e-7) for r in rr], "s--", label=f"{sc}: excess RMS")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("penalty weight (position, velocity, stopping distance alike)")
    ax.set_ylabel("[rad]")
    ax.set_title("Weighted-cost QP (qp-direct): weights trade safety against tracking")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    fig.tight_layout()
    p = figdir / "qp_weights.png"
    save(fig, p)
    return p


ASSUMPTIONS = """\
- Plant: planar rigid two-link arm of docs/design.md §1, links as uniform slender rods (lci = li/2,
  Ii = mi li²/12; the paper gives only masses and lengths), horizontal (g = 0) unless the
  scenario says otherwise. Integrated with RK4 sub-steps of ≤ 0.1 ms under a zero-order-hold
  torque clipped to the actuator limits; violations are measured on the sub-step grid.
- Control period δt = 1 ms unless stated; Gauss–Seidel (the torque computed at t acts over
  [t, t+δt]). All methods share the computed-torque law (kp = {kp:g} 1/s², kv = {kv:g} 1/s,
  critically damped, checked with `control.damp`) and the same model (exact, except the
  `mismatch` scenario, where the plant is 5 % heavier; the certificate then proves nothing).
- Per-step times are wall-clock, measured in one run on this shared 2-core machine (numba
  kernels compiled before timing), for every method on the same path: "step" is the whole
  `step()` call from the same simulator loop (input checks, the method, the Command);
  "decision" is the method's own core alone (the guard's compiled kernel; the QP's solve
  call; a law's evaluation). Ratios are taken within one run; compare orders of magnitude.
- Interventions are counted alike for every method: steps whose applied torque differs from
  the nominal law's (clipped to the limits) by more than 1e-6 τ_max on a joint, the nominal
  recorded outside the timed call.
- Chatter counts torque sign changes per second (each joint, ignoring |τ| below 1 % of τ_max).
- The certificate assumes the measured state is the true one. Measurement noise (the `noise`
  scenario) is outside what it proves: there every method, the guard included, violates.
- The cvxpy QP (`qp`, the slowest method per step) runs at each scenario's first control period only;
  `qp-direct` (the same QP through OSQP) covers the δt sweeps and the weight sweep.
- `sampled` is the guard with the interval enclosure replaced by sampling (3 points of each
  velocity box, N = 5 points of each stopping path) and accepting on that alone, as the paper
  does, without the guard's backup-plan check; its violations do not change with N.
- The interval guard accepts an action only when its braking plan from the next state comes to
  rest inside the limits (docs/design.md §4), and by default certifies each torque both applied
  at once and one step late (§5); the library scenarios run Gauss–Seidel, the safety sweeps
  below both orderings.
""".format(kp=GuardParams().kp, kv=GuardParams().kv_eff)


def _img(p: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(p.read_bytes()).decode()


_CSS = ("body{font-family:system-ui,sans-serif;max-width:1150px;margin:1.5em auto;padding:0 1em;color:#222}"
        "table{border-collapse:collapse;font-size:12px;margin:0.5em 0 1.5em}td,th{border:1px solid #ccc;"
        "padding:2px 6px;text-align:right}th{background:#f0f0f0}td:first-child{text-align:left}"
        "tr.bad td{background:#fde0dd}img{max-width:100%;border:1px solid #eee}figure{margin:1em 0}"
        "figcaption{font-size:12px;color:#555}code{background:#f6f6f6}")


def _inline(md: str) -> str:
    """Markdown inline text as HTML: escaped, with `code` spans."""
    import re
    return re.sub(r"`([^`]+)`", r"<code>\1</code>", html.escape(md))


class _Page:
    """The report written once, in Markdown and HTML side by side."""

    def __init__(self, title: str):
        self.md = [f"# {title}", ""]
        self.h = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
                  f"<style>{_CSS}</style></head><body>", f"<h1>{html.escape(title)}</h1>"]

    def heading(self, level: int, text: str, note: str = "") -> None:
        self.md += [f"{'#' * level} {text}" + (f" — {note}" if note else ""), ""]
        self.h.append(f"<h{level}>{html.escape(text)}</h{level}>")
        if note:
            self.h.append(f"<p>{html.escape(note)}</p>")

    def para(self, md: str, h: str | None = None) -> None:
        """A paragraph; ``h`` is its HTML when it differs from the escaped Markdown."""
        self.md += [md, ""]
        self.h.append(f"<p>{h if h is not None else _inline(md)}</p>")

    def table(self, rows, extra=()) -> None:
        self.md += [_table_md(rows, extra), ""]
        self.h.append(_table_html(rows, extra))

    def grid(self, rows: list[dict]) -> None:
        """A plain table of already formatted cells, the keys of the first row as header."""
        if not rows:
            return
        head = list(rows[0])
        self.md += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head),
                    *["| " + " | ".join(str(r[k]) for k in head) + " |" for r in rows], ""]
        cells = "".join(f"<th>{html.escape(k)}</th>" for k in head)
        body = "".join("<tr>" + "".join(f"<td>{html.escape(str(r[k]))}</td>" for k in head)
                       + "</tr>" for r in rows)
        self.h.append(f"<table><tr>{cells}</tr>{body}</table>")

    def bullets(self, lines) -> None:
        self.md += [f"- {line}" for line in lines] + [""]
        self.h += ["<ul>", *[f"<li>{_inline(line)}</li>" for line in lines], "</ul>"]

    def figure(self, title: str, path: Path, caption: str) -> None:
        self.md += [f"### {title}", "", f"![{title}](figures/{path.name})", "", caption, ""]
        self.h.append(f"<figure><img src='{_img(path)}' alt='{html.escape(title)}'><figcaption>"
                      f"{html.escape(title)}. {html.escape(caption)}</figcaption></figure>")

    def write(self, out: Path) -> None:
        (out / "README.md").write_text("\n".join(self.md))
        (out / "index.html").write_text("\n".join(self.h + ["</body></html>"]))


def _figures(out: Path, recs, valid_zone: bool):
    """Every figure as ``(title, path, caption)``, and the valid-zone counts."""
    figdir = out / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    figs = []
    for sc in ("paper-high", "paper-low"):
        for p in _fig_paper(out, figdir, sc):
            figs.append((f"{sc}: {p.stem.split('_')[-1]}", p, ""))
    figs.append(("Phase portrait", _fig_phase(figdir),
                 "python-control's phase_plane_plot of ë + kv ė + kp e = 0; every state on a ray "
                 "ė = −(k/2)e reaches the limit along it without overshoot."))
    vz_counts = []
    if valid_zone:
        p, vz_counts = _fig_valid_zone(figdir)
        figs.append(("Valid zone", p, "Green: proven by the interval certificate. Red: accepted by "
                     "5-point sampling although the dense path needs more than τ_max."))
        p, regions = _fig_certified_region(figdir)
        share = "; ".join(f"{name}: " + ", ".join(
            f"±{u * 100:g} % {f * 100:.0f} %" for u, f in zip(r.uncertainties, r.fraction()))
            for name, r in regions.items())
        figs.append(("Certified region vs declared uncertainty", p,
                     "States of joint 1 (joint 2 at rest at 0.5 rad, δt = 1 ms) whose braking "
                     "plan the robust guard certifies on its worst-case plant, for a declared "
                     f"param_uncertainty of 0 to 20 %. Share of the grid certified: {share}."))
    figs.append(("Safety vs tracking", _fig_tradeoff(figdir, recs), ""))
    for title, p in (("Latency", _fig_latency(figdir, out)), ("δt sweep", _fig_dt(figdir, recs)),
                     ("QP weight sweep", _fig_weights(figdir, recs))):
        if p is not None:
            figs.append((title, p, ""))
    return figs, vz_counts


def _safety_line(e: dict) -> str:
    """One entry of ``safety.json`` (a sweep or an attack) as a sentence."""
    return _safety_sentence(e) + (f" (guard at commit {e['commit']})" if e.get("commit") else "")


def _safety_sentence(e: dict) -> str:
    if e["kind"] == "sweep":
        per = "; ".join(f"{k}: {v['n']} runs, {v['violations']} violations, "
                        f"min clearance {v['min_clearance_rad']:.2e} rad"
                        for k, v in e["per_dt"].items())
        return (f"`{e['label']}` ({', '.join(e['masters'])}): {e['n']} scenarios, "
                f"{e['violations']} violations, {e['fallback_steps']} fallback steps, "
                f"smallest clearance {e['min_clearance_rad']:.2e} rad, slowest step "
                f"{e['step_us_max'] / 1e3:.1f} ms. Per δt: {per}.")
    ran = (f", {e['run']} of them run (the others' guards build on another certificate)"
           if e.get("run", e["tried"]) != e["tried"] else "")
    return (f"`{e['label']}`: {e['tried']} scenarios{ran}, {e['t_end_s']:g} s each, in "
            f"{e['wall_s']:.0f} s: {e['violations']} violations, {e['fallback_steps']} "
            f"fallback steps, smallest clearance {e['min_clearance_rad']:.2e} rad "
            f"(worst by the search's score: {e['worst']['description']}, "
            f"δt = {e['worst']['dt'] * 1e3:g} ms)"
            + (f"; worst scenarios in `{Path(e['scenarios_file']).name}`."
               if e.get("scenarios_file") else "."))


def _violation_note(rows) -> str:
    bad = [f"{r['guard']} ({r['max_violation_rad']:.2g} rad)" for r in rows if r["max_violation_rad"] > 0]
    return ("violated: " + ", ".join(bad)) if bad else "no method violated a limit"


def _read_json(path: Path, default):
    return json.loads(path.read_text()) if path.exists() else default


def _section_tables(page: _Page, recs) -> None:
    """Headlines, every scenario, the δt sweep and the QP weight sweep."""
    for sc in ("paper-high", "paper-low"):
        rows = headline_rows(recs, sc)
        if rows:
            page.heading(2, f"Headline: {sc} at δt = 1 ms")
            page.table(rows, _ratio_extra(rows))
    page.heading(2, "Every scenario at its first control period")
    for sc in sorted({r["scenario"] for r in recs}):
        dt = min(r["dt"] for r in recs if r["scenario"] == sc)
        rows = headline_rows(recs, sc, dt)
        page.heading(3, f"{sc} (δt = {dt * 1e3:g} ms)", _violation_note(rows))
        page.table(rows)
    sweep = [r for r in recs if r["scenario"].startswith("paper-") and not r.get("variant")
             and r["dt"] > 1.5e-3]
    if sweep:
        page.heading(2, "Control-period sweep (paper scenarios)")
        for sc in ("paper-high", "paper-low"):
            for dt in sorted({r["dt"] for r in sweep if r["scenario"] == sc}):
                page.heading(3, f"{sc} at δt = {dt * 1e3:g} ms")
                page.table(headline_rows(recs, sc, dt))
    wrows = [r for r in recs if r.get("variant", "").startswith("w=")]
    if wrows:
        page.heading(2, "QP weight sweep")
        page.table(sorted(wrows, key=lambda r: (r["scenario"], float(r["variant"][2:]))))


def _section_robust(page: _Page, robust: dict | None, safety: list = ()) -> None:
    """``robust.json`` (``benchmarks/robust.py``): what each declaration costs on the paper
    scenarios at 1 ms, and the safety runs at every δt (docs/design.md §11); the randomized
    sweeps and attacks of ``safety.json`` run with declared uncertainty, violations first."""
    if not robust:
        return
    rows = robust["rows"]
    page.heading(2, "Declared uncertainty (robust guard, paper scenarios)")
    declared = [e for e in safety if "--uncertainty" in e["label"] or "--noise" in e["label"]]
    bad = [e for e in declared if e["violations"]]
    totals = {}
    for e in declared:
        for kind, d in e.get("per_certificate", {}).items():
            t = totals.setdefault(kind, [0, 0, 0])
            t[0] += d["n"]
            t[1] += d["violations"]
            t[2] += d["fallback_steps"]
    if bad:
        tube_bad = totals.get("tube", [0, 0, 0])[1]
        page.para("Not yet safe on randomized scenarios: with declared uncertainty the "
                  "guard violated a limit in " + "; ".join(
                      f"`{e['label']}`: {e['violations']} of {e.get('n', e.get('tried'))} "
                      f"(worst {-e['min_clearance_rad']:.2g} rad)" for e in bad)
                  + (". None of these runs rested on a tube: they ran on the worst-case "
                     "rollout, which the guard falls back on (with a warning) where the declared "
                     "box admits no tube, and whose plan for two coupled joints is not proven "
                     if not tube_bad else ". Some rested on a tube: a bug in the tube ")
                  + "(docs/design.md §11); the scenarios are in `robust_violations.toml` and "
                  "`attack_robust_scenarios.toml`.")
    if totals:
        page.para("By the certificate the guard ran on (`IntervalGuard.certificate`; sweeps that "
                  "record it): the `tube` encloses every path of every plant of the declared box, "
                  "on bounds proven by an interval search (its own map runs in floating point); "
                  "the `worst-case rollout` is not proven. " + "; ".join(
                      f"{kind}: {n} runs, {v} with a violation, {f} mode-2 steps"
                      for kind, (n, v, f) in sorted(totals.items())) + ".")
    page.para(f"Written by `benchmarks/robust.py` at commit {robust['commit']}: the plant a "
              "corner of the ±10 % box when parameters are declared, noise |n_q| ≤ 1e-4 rad, "
              "|n_dq| ≤ 1e-3 rad/s when noise is (uniform under Gauss–Seidel, worst-case under "
              f"Jacobi). {robust['runs']} runs: {robust['violations']} with a violation of the "
              f"true state, {robust['fallback_steps']} uncertified (mode 2) steps.")
    cost = [r for r in rows if r["dt"] == 0.001 and r["master"] == "gauss-seidel"]
    page.heading(3, "What each declaration costs at δt = 1 ms (Gauss–Seidel)")
    page.grid([{"scenario": r["scenario"], "declared": r["declared"],
                 "certificate": r.get("certificate", "?"),
                 "max viol [rad]": f"{r['max_violation_rad']:.1e}",
                 "excess RMS [rad]": f"{r['excess_rms_rad']:.2e}", "mode 2": r["fallbacks"],
                 "p50 [µs]": f"{r['step_us_p50']:.0f}", "p99 [µs]": f"{r['step_us_p99']:.0f}"}
                for r in cost])
    page.heading(3, "Safety at every control period")
    page.grid([{"scenario": r["scenario"], "δt [ms]": f"{r['dt'] * 1e3:g}",
                 "declared": r["declared"], "certificate": r.get("certificate", "?"),
                 "master": r["master"], "noise": r["noise"],
                 "max viol [rad]": f"{r['max_violation_rad']:.1e}",
                 "min clearance [rad]": f"{r['min_clearance_rad']:.1e}", "mode 2": r["fallbacks"]}
                for r in rows if not (r["dt"] == 0.001 and r["master"] == "gauss-seidel")])


def _section_tube_coverage(page: _Page, cov: dict | None) -> None:
    """``tube_coverage.json`` (``benchmarks/tube_coverage.py``): on how many randomized arms
    the declared box admits a tube, and why the others do not (docs/design.md §11)."""
    if not cov:
        return
    s = cov["summary"]
    page.heading(3, f"Where the tube exists (randomized arms, ±{cov['uncertainty'] * 100:g} %)")
    page.para(
        f"Written by `benchmarks/tube_coverage.py` at commit {cov['commit']} (sweep seed "
        f"{cov['seed']}, its first {s['arms']} arms): a tube on {s['tube']}. Without one: "
        f"{s['no_tube_shares']} whose bounds on the plant's deviation fail the per-joint "
        "contraction condition (1 − R11)(1 − R22) > R12 R21 (no arm with a tube fails it, "
        f"{s['tube_despite_shares']} here), {s['no_tube_vertical']} vertical arms whose gravity "
        f"error the decoupled brake cannot be shown to hold, {s['no_tube_other']} others. The "
        f"eigenvalues of M_p⁻¹ M stay within [{s['eig_min']:.2f}, {s['eig_max']:.2f}] over the "
        "box's corners on every arm: a certificate in the inertia's norm would contract where "
        "the per-entry one cannot (not built). Those arms run on the worst-case rollout, "
        "which is not proven.")
    if "sym_contracts" in s:
        page.para(
            "Sampled, the coordinates such a tube would be built in: in the speeds M^½ v the "
            f"per-entry condition holds on {s['sym_contracts']} of {s['arms']} arms (least "
            f"margin {s['sym_margin_min']:.2f}); the plant's gravity error is at most "
            f"{s['torque_push_max']:.2f} of a joint's torque slack on the vertical arms, "
            f"where, seen in accelerations against the braking box, it reaches "
            f"{s['gravity_share_max']:.3g}"
            + (f"; a brake set in M^½ s with one box of commands can cancel it with at most "
               f"{s['sigma_push_max']:.2f} of the slack" if "sigma_push_max" in s else "")
            + ". Both are necessary for a tube in those coordinates, not sufficient, and "
              "sampled, not proven.")


def _pcts(d: dict) -> str:
    return f"{d['p50']:g} / {d['p99']:g} / {d['max']:g}"


def _section_latency(page: _Page, lat: dict | None, wbs=()) -> None:
    """``latency.json`` (``benchmarks/latency.py``): start-up, the Python API beside a bare
    OSQP solve, ``ArmGuard.fmu`` at every δt, and the work bound's trade-off, all measured
    side by side in one run; ``wbs``: records of ``benchmarks/work_bound.py`` (the bound on
    randomized scenarios)."""
    if not lat:
        return
    page.heading(2, "Latency (one run, side by side)")
    page.para(
        f"Written by `benchmarks/latency.py` at commit {lat.get('commit', '?')}; times in µs as "
        f"p50 / p99 / max. Start-up: {lat['startup_cold_s']:.0f} s with an empty numba cache "
        f"(compile), {lat['startup_cached_s']:.1f} s cached; `ArmGuard.fmu` instantiated with "
        f"an empty cache home {lat['fmu_cold_start_s']:.1f} s (its kernels ship compiled). "
        "A 5 s co-simulation through the three FMUs: "
        + ", ".join(f"{k.split(' ')[0]} {min(v):.2f}–{max(v):.2f} s" for k, v in
                    lat["fmu_paper_high"].items() if k.endswith("wall [s]")) + ".")
    page.heading(3, "Python API, paper-high and paper-low at 1 ms")
    page.grid([{"method": k, "step() [µs]": _pcts(v["step"]) if "step" in v else "",
                "decision [µs]": _pcts(v["decision"])} for k, v in lat["python_api_1ms"].items()])
    page.heading(3, "ArmGuard.fmu in fmpy, paper-high")
    bkey = next((k for k in next(iter(lat["fmu_paper_high"].values())) if k.endswith(" doStep")
                 and k.startswith("max_plan_steps")), None)
    page.grid([{"δt": k, "doStep [µs]": _pcts(v["doStep"]),
                "first doStep [µs]": ", ".join(f"{u:g}" for u in v["first_us"]),
                "p50 overhead over the kernel [µs]": ", ".join(f"{u:g}" for u in v["p50_overhead_us"]),
                "defaults: doStep [µs]": _pcts(v["defaults_doStep"]),
                **({f"{bkey} [µs]": _pcts(v[bkey])} if bkey else {})}
               for k, v in lat["fmu_paper_high"].items() if isinstance(v, dict)])
    wb = lat.get("work_bound_1ms")
    if wb:
        page.heading(3, "The work bound (GuardParams.max_plan_steps) at 1 ms")
        page.para("Plant = model; 0 is the unbounded guard (the default). A bound refuses the "
                  "new actions whose plans would take the decision past it, which is sound; "
                  "what it costs is tracking (docs/design.md §4.5).")
        page.grid([{"scenario": sc, "bound": b, "certificate": r["certificate"],
                    "max viol [rad]": f"{r['max_violation_rad']:.1e}",
                    "excess RMS [rad]": f"{r['excess_rms_rad']:.3e}",
                    "flips/s": r["torque_flips_per_s"], "mode 2": r["fallbacks"],
                    "decision [µs]": _pcts(r["decision"]),
                    "plan steps": _pcts(r["plan_steps"])}
                   for sc, rows in wb.items() for b, r in rows.items()])
    for wr in wbs:
        s = wr["summary"]
        u = wr.get("uncertainty", 0.0)
        box = (f"±{u * 100:g} % declared ({', '.join(f'{v} on the {k}' for k, v in s['certificates'].items())})"
               if u else "the exact model")
        page.para(
            f"On {s['runs']} randomized scenarios (`benchmarks/work_bound.py`, seed "
            f"{wr['seed']}, commit {wr['commit']}; δt 1–20 ms, both orderings, "
            f"{box}), each run with and without a bound of {s['bound']}: violations "
            f"{s['violations']['free']} and {s['violations']['bounded']}"
            + (f" (on the tube {vt['free']} and {vt['bounded']})"
               if (vt := s.get("violations_by_certificate", {}).get("tube")) and u else "")
            + ", mode-2 steps "
            f"{s['fallback_steps']['free']} and {s['fallback_steps']['bounded']}; the most plan "
            f"steps one decision spent on new actions {s['new_plan_steps_max']['free']} and "
            f"{s['new_plan_steps_max']['bounded']} ({s['plan_steps_max']['free']} and "
            f"{s['plan_steps_max']['bounded']} with the backup's own check); the bounded excess "
            f"RMS above 1.1× the unbounded one on {s['excess_ratio_over_1.1']} runs, above 2× "
            f"on {s['excess_ratio_over_2']}.")


def build_report(out: Path = Path("reports"), valid_zone: bool = True) -> list[Path]:
    """Write ``index.html`` and ``README.md`` (and the figures) into ``out``."""
    out = Path(out)
    recs = load_results(out)
    figs, vz_counts = _figures(out, recs, valid_zone)
    page = _Page("armguard benchmark report")
    page.para("Generated by `armguard report` from `results.json` (every number below comes "
              "from it). Interval-analysis joint-limit guard (`interval`) against the methods "
              "people use instead, on the same plant and runner. Rows with a limit violation "
              "are shaded red in the HTML page.")
    fmu = _read_json(out / "fmu.json", None)
    if fmu:
        page.heading(2, "Through the FMUs (fmpy)")
        page.bullets([f"{k}: {v}" for k, v in fmu.items()])
    safety = _read_json(out / "safety.json", [])
    if safety:
        page.heading(2, "Safety sweeps and attack (interval guard, default parameters)")
        page.para("Written by `benchmarks/safety.py`. A violation here would be a bug to fix, "
                  "not a number to report: the guard is meant to have none.")
        page.bullets([_safety_line(e) for e in safety])
    _section_robust(page, _read_json(out / "robust.json", None), safety)
    _section_tube_coverage(page, _read_json(out / "tube_coverage.json", None))
    _section_latency(page, _read_json(out / "latency.json", None),
                     [w for w in (_read_json(out / f, None) for f in
                                  ("work_bound.json", "work_bound_robust.json")) if w])
    _section_tables(page, recs)
    if vz_counts:
        page.heading(2, "Valid zone: certificate vs sampling")
        page.bullets([f"{title}: {n} states; truly valid {nt}; certified {ni} (certified but "
                      f"invalid: {ni_bad}); sampling accepts {ns_bad} infeasible ones"
                      for title, ni, nt, ns_bad, ni_bad, n in vz_counts])
    page.heading(2, "Figures")
    for title, p, cap in figs:
        page.figure(title, p, cap)
    page.heading(2, "Assumptions")
    page.bullets([line[2:] for line in ASSUMPTIONS.replace("\n  ", " ").splitlines()
                  if line.startswith("- ")])
    page.write(out)
    return [out / "index.html", out / "README.md", *[p for _, p, _ in figs]]
