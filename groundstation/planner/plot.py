"""A plan as a picture, like the paper's Figure 7: route map with obstacles, and a Gantt chart of
each UAV's fly / detect / handle / assess activities with its slack. The only module here that
writes a file; matplotlib (headless Agg) is imported only when called."""
from __future__ import annotations

from groundstation.planner.types import Plan
from groundstation.scenario import Scenario

COLORS = {"fly": "#9ecae1", "detect": "#fdae6b", "handle": "#e6550d", "assess": "#31a354",
          "wait": "#d9d9d9", "slack": "#756bb1"}


def plot_plan(plan: Plan, scenario: Scenario, path: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch, Rectangle

    fig, (ax, gx) = plt.subplots(1, 2, figsize=(15, 6.5), gridspec_kw={"width_ratios": [1, 1.4]})
    cmap = plt.get_cmap("tab10")
    for ob in scenario.obstacles:
        ax.add_patch(Rectangle(ob.min[:2], ob.max[0] - ob.min[0], ob.max[1] - ob.min[1], color="#636363",
                               alpha=0.5, zorder=1))
        ax.annotate(f"{ob.max[2]:.0f} m", ((ob.min[0] + ob.max[0]) / 2, (ob.min[1] + ob.max[1]) / 2),
                    ha="center", fontsize=8, color="white")
    late = set(plan.late_targets)
    for t in scenario.targets:
        ax.plot(*t.position[:2], "o", ms=7, color="red" if t.id in late else "black", zorder=3)
        ax.annotate(str(t.id), t.position[:2], textcoords="offset points", xytext=(4, 4), fontsize=8)
    for n, r in enumerate(plan.routes):
        c = cmap(n % 10)
        start = scenario.uav(r.uav).start
        pts = [start] + [p for v in r.schedule for p in v.path] + list(r.home_path)
        ax.plot([p[0] for p in pts], [p[1] for p in pts], "-", color=c, lw=1.8, zorder=2,
                label=f"UAV {r.uav} ({scenario.type_of(r.uav).name})")
        ax.plot(*start[:2], "^", ms=10, color=c, zorder=3)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title(f"{scenario.mission.name}: routes ({plan.objective}, {plan.solver})")
    ax.legend(fontsize=8, loc="best")

    for y, r in enumerate(plan.routes):
        t = r.ready
        for v in r.schedule:
            bars = [("fly", t, v.arrival), ("wait", v.arrival, v.start), ("detect", v.start, v.detect_end),
                    ("handle", v.detect_end, v.handle_end), ("assess", v.handle_end, v.end)]
            for kind, a, b in bars:
                if b > a + 1e-9:
                    gx.barh(y, b - a, left=a, height=0.6, color=COLORS[kind], edgecolor="white", lw=0.5)
            if v.slack > 1e-6:       # slack before this target, drawn as a thin bar after its arrival
                gx.barh(y + 0.38, v.slack, left=v.arrival, height=0.12, color=COLORS["slack"])
            gx.annotate(str(v.target), ((v.start + v.end) / 2, y), ha="center", va="center", fontsize=7)
            gx.plot([v.deadline] * 2, [y - 0.35, y + 0.35], color="red" if v.late else "black", lw=0.8)
            t = v.end
        if r.end > t + 1e-9:
            gx.barh(y, r.end - t, left=t, height=0.6, color=COLORS["fly"], edgecolor="white", lw=0.5)
    gx.set_yticks(range(len(plan.routes)), [f"UAV {r.uav}" for r in plan.routes])
    gx.invert_yaxis()
    gx.set_xlabel("mission time (s); black ticks: deadlines; purple: slack before each target")
    gx.set_title(f"makespan {plan.makespan:.0f} s, distance {plan.total_distance:.0f} m, "
                 f"flexibility {plan.flexibility:.0f}" + ("" if plan.feasible else ", INFEASIBLE"))
    gx.legend(handles=[Patch(color=c, label=k) for k, c in COLORS.items()], fontsize=8, ncol=6,
              loc="upper center", bbox_to_anchor=(0.5, -0.12))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
