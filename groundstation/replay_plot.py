"""`swarm replay FILE --plot OUT.png`: the flown tracks against the planned routes, and a Gantt chart of
planned versus actual work, drawn with matplotlib from what `groundstation.replay.load` read."""
from __future__ import annotations

from groundstation.replay import Replay, scenario_of


def plot(rp: Replay, out: str) -> None:
    """Tracks (LocationFix) against the planned routes, and a Gantt chart planned vs actual."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from swarmlink.geo import geodetic_to_enu

    sc = scenario_of(rp.recording)
    plan = rp.tally.plan or rp.recording.plan()
    origin = (sc.mission.origin.lat, sc.mission.origin.lon, sc.mission.origin.alt) if sc else None
    if origin is None and rp.tracks:
        first = next(iter(rp.tracks.values()))[0]
        origin = first[1:]
    fig, (ax, gx) = plt.subplots(1, 2, figsize=(14, 6))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    col = {}
    for i, u in enumerate(sorted(set(rp.tracks) | set(rp.tally.uavs))):
        col[u] = colours[i % len(colours)]
    for u, pts in sorted(rp.tracks.items()):
        enu = [geodetic_to_enu(lat, lon, alt, *origin) for _, lat, lon, alt in pts]
        ax.plot([p[0] for p in enu], [p[1] for p in enu], "-", color=col[u], label=f"UAV {u} flown")
    if sc:
        for ob in sc.obstacles:
            ax.add_patch(plt.Rectangle(ob.min[:2], ob.max[0] - ob.min[0], ob.max[1] - ob.min[1], color="0.8"))
        for tg in sc.targets:
            ax.plot(*tg.position[:2], "kx")
            ax.annotate(str(tg.id), tg.position[:2], textcoords="offset points", xytext=(4, 4))
        if plan:
            for r in plan.get("routes", []):
                try:
                    pts = [sc.uav(r["uav"]).start] + [sc.target(x).position for x in r["targets"]]
                except KeyError:
                    continue
                ax.plot([p[0] for p in pts], [p[1] for p in pts], "--", color=col.get(r["uav"], "k"),
                        alpha=0.6, label=f"UAV {r['uav']} planned")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("flown tracks vs planned routes")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small")
    # Gantt: planned schedule (thin, hatched) over actual start..done (solid)
    uavs = sorted(col)
    for row, u in enumerate(uavs):
        for r in (plan or {}).get("routes", []):
            if r.get("uav") == u:
                for s in r.get("schedule", []):
                    gx.barh(row + 0.2, s["end"] - s["start"], left=s["start"], height=0.3, color=col[u],
                            alpha=0.35, hatch="//")
                    gx.text(s["start"], row + 0.2, str(s["target"]), fontsize=7, va="center")
        ut = rp.tally.uavs.get(u)
        if ut:
            for e in ut.done:
                start = ut.started.get(e["target"], e["time"])
                gx.barh(row - 0.2, e["time"] - start, left=start, height=0.3,
                        color="red" if e["late"] else col[u])
                gx.text(start, row - 0.2, str(e["target"]), fontsize=7, va="center", color="white")
                gx.plot([e["deadline"]] * 2, [row - 0.4, row + 0.4], ":", color="k", lw=0.8)
    gx.set_yticks(range(len(uavs)), [f"UAV {u}" for u in uavs])
    gx.set_xlabel("mission time (s)")
    gx.set_xlim(left=0)
    gx.set_title("planned (hatched) vs actual (solid; red = late; dotted = deadline)")
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
