"""Figures (plotting kept apart from computing): the paper's Figs 4–6 and phase planes."""
from __future__ import annotations

import numpy as np

__all__ = ["fig_joint_angles", "fig_velocities", "fig_path", "fig_paper", "fig_certified_region",
           "save"]


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _fig_joint_series(traces: dict, limits, key: str, title: str):
    """Angles (``key='q'``, paper Fig 4) or velocities (``'dq'``, Fig 5) vs time: the
    reference, every trace (the interval guard solid) and, for angles, the limits."""
    plt = _plt()
    fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    first = next(iter(traces.values()))
    unit = "rad" if key == "q" else "rad/s"
    for j, ax in enumerate(axes):
        ax.plot(first.t, getattr(first, key + "_ref")[:, j], "k-", lw=1.4, label="reference")
        for name, tr in traces.items():
            ax.plot(tr.t, getattr(tr, key)[:, j], lw=1.1, ls="-" if name == "interval" else "--",
                    label=name)
        if key == "q":
            ax.axhline(limits.q_max[j], color="r", lw=0.8, ls=":", label="limit")
            ax.axhline(limits.q_min[j], color="r", lw=0.8, ls=":")
        ax.set_ylabel(f"{key}{j + 1} [{unit}]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=5)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def fig_joint_angles(traces: dict, limits, title=""):
    """Paper Fig 4: joint angles vs time for each trace, reference and limits."""
    return _fig_joint_series(traces, limits, "q", title or "Joint angles (paper Fig 4)")


def fig_velocities(traces: dict, limits, title=""):
    """Paper Fig 5: joint velocities vs time."""
    return _fig_joint_series(traces, limits, "dq", title or "Joint velocities (paper Fig 5)")


def fig_path(traces: dict, arm, title=""):
    """Paper Fig 6: end-effector path in the x–y plane."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 5))
    first = next(iter(traces.values()))
    qr = first.q_ref
    xr = arm.l1 * np.cos(qr[:, 0]) + arm.l2 * np.cos(qr[:, 0] + qr[:, 1])
    yr = arm.l1 * np.sin(qr[:, 0]) + arm.l2 * np.sin(qr[:, 0] + qr[:, 1])
    ax.plot(xr, yr, "k-", lw=1.2, label="reference")
    for name, tr in traces.items():
        ax.plot(tr.xy[:, 0], tr.xy[:, 1], lw=1.1, ls="-" if name == "interval" else "--", label=name)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.suptitle(title or "End-effector path (paper Fig 6)")
    fig.tight_layout()
    return fig


def save(fig, path):
    fig.savefig(path, dpi=110)
    _plt().close(fig)


def fig_paper(traces: dict, scenario, stem) -> list:
    """Write Figs 4–6 for ``traces`` (anything with ``t, q, dq, q_ref, dq_ref, xy``) as
    ``{stem}_angles.png`` etc.; returns the paths."""
    out = []
    for suffix, fig in (("angles", fig_joint_angles(traces, scenario.limits, f"{scenario.key}: joint angles")),
                        ("velocities", fig_velocities(traces, scenario.limits, f"{scenario.key}: joint velocities")),
                        ("path", fig_path(traces, scenario.arm, f"{scenario.key}: end-effector path"))):
        p = f"{stem}_{suffix}.png"
        save(fig, p)
        out.append(p)
    return out


def fig_certified_region(regions: dict, title=""):
    """The boundary of each :class:`bench.phase.CertifiedRegion` (``{panel title: region}``)
    per declared uncertainty, on the phase plane of joint 1 (certified below each line)."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(regions), figsize=(5.6 * len(regions), 4.6), squeeze=False)
    for ax, (name, region) in zip(axes[0], regions.items()):
        colors = plt.cm.viridis(np.linspace(0.0, 0.85, len(region.uncertainties)))
        for k, (u, c) in enumerate(zip(region.uncertainties, colors)):
            # proven (the tube) solid, the worst-case rollout's (not proven) dashed
            kind = region.certificates[k] if region.certificates else ""
            ls = "--" if kind == "worst-case rollout" else "-"
            if region.certified[k].any() and not region.certified[k].all():
                ax.contour(region.e, region.v, region.certified[k].astype(float), levels=[0.5],
                           colors=[c], linewidths=1.8, linestyles=ls)
            ax.plot([], [], color=c, lw=1.8, ls=ls,
                    label=f"±{u * 100:g} % ({kind or 'exact'}): "
                          f"{region.fraction()[k] * 100:.0f} % certified")
        ax.set_xlabel("distance of joint 1 to its upper limit [rad]")
        ax.set_ylabel("speed of joint 1 toward it [rad/s]")
        ax.set_title(name, fontsize=9)
        ax.legend(fontsize=8, loc="lower right")
        ax.grid(alpha=0.3)
    fig.suptitle(title or "Certified region of joint 1 (joint 2 at rest) as the declared "
                          "uncertainty grows; dashed: the worst-case rollout, not proven", fontsize=10)
    fig.tight_layout()
    return fig
