"""Validation against measured crowds (issue 30): the fundamental diagram in a periodic corridor
against Weidmann (1993), uni- and bidirectional, and the bottleneck's specific flow against Seyfried
et al. (2009) / Kretz et al. (2006), measured with PedPy (sfmnn.experiments.crowd_validation).

    .venv/bin/pip install pedpy==1.5.1   # or: pip install -e .[validation]
    nice .venv/bin/python bench/validation.py [--densities 0.5,1,1.5,2,3,4] [--doors 0.8,1.2,1.6,2.4]
        [--seconds 40] [--figure docs/figures/fundamental_diagram.png] [--bottleneck-figure docs/figures/bottleneck_flow.png]
        [--radius 0.25,0.35] [--rimea-9 0.3333 [--rimea-9-seconds 400]]   (an empty list skips its part: --densities "")

Prints Markdown tables (density set and measured, speed, Weidmann's) and draws the figures;
--rimea-9 SCALE adds RiMEA test 9 (a 30 m x 20 m room times SCALE per side, 1000 x SCALE^2 walkers,
four 1 m exits, then two): the times until half, 90%, 95% and all walkers left.
"""

import argparse
import json

import numpy as np

from sfmnn.experiments.crowd_validation import SEYFRIED_SPECIFIC_FLOW, bottleneck_flow, fundamental_point, rimea_9, weidmann_speed


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--densities", default="0.5,1,1.5,2,3,4")
    ap.add_argument("--doors", default="0.8,1.2,1.6,2.4")
    ap.add_argument("--seconds", type=float, default=40.0)
    ap.add_argument("--length", type=float, default=20.0)
    ap.add_argument("--radius", default="", help="body radii low,high m for the bottleneck runs besides the default")
    ap.add_argument("--rimea-9", type=float, help="RiMEA test 9 at this scale of the room's sides (1: 30 m x 20 m, 1000 walkers)")
    ap.add_argument("--rimea-9-seconds", type=float, default=400.0)
    ap.add_argument("--figure")
    ap.add_argument("--bottleneck-figure")
    ap.add_argument("--json")
    args = ap.parse_args()
    rows = []
    print("| flow | density set (/m^2) | measured (/m^2) | speed (m/s) | Weidmann (m/s) |\n|---|---|---|---|---|")
    for bidirectional in (False, True):
        for rho in (float(s) for s in args.densities.split(",") if s):
            p = fundamental_point(rho, bidirectional, length=args.length, seconds=args.seconds, settle=args.seconds / 2)
            rows.append(p)
            print(f"| {'bi' if bidirectional else 'uni'} | {rho:g} | {p['density']:.2f} | {p['speed']:.2f} | {p['weidmann']:.2f} |", flush=True)
    radii = [None] + ([tuple(float(s) for s in args.radius.split(","))] if args.radius else [])
    flows = []
    print("\n| door (m) | radii (m) | passed | specific flow (/(m s)) |\n|---|---|---|---|")
    for radius in radii:
        for door in (float(s) for s in args.doors.split(",") if s):
            f = bottleneck_flow(door, **({} if radius is None else {"radius": radius}))
            f["radius"] = radius or (0.25, 0.35)
            flows.append(f)
            print(f"| {door:g} | {f['radius'][0]:g}-{f['radius'][1]:g} | {f['passed']} | {f['specific_flow']:.2f} |", flush=True)
    room = []
    if args.rimea_9:
        print("\n| RiMEA 9, scale | exits open | walkers | half out (s) | 90% (s) | 95% (s) | all (s) | left inside |\n|---|---|---|---|---|---|---|---|")
        for exits in (4, 2):
            r = rimea_9(exits, scale=args.rimea_9, seconds=args.rimea_9_seconds) | {"open_exits": exits, "scale": args.rimea_9}
            room.append(r)
            t = r["times"]
            print(f"| {args.rimea_9:g} | {exits} | {r['peds']} | {t[0.5]:.1f} | {t[0.9]:.1f} | {t[0.95]:.1f} | {t[1.0]:.1f} | {r['left_inside']} |",
                  flush=True)
    if args.json:
        with open(args.json, "w") as out:
            json.dump({"fundamental": rows, "bottleneck": flows, "rimea_9": room}, out, indent=1)
    if args.figure or args.bottleneck_figure:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    if args.figure:
        fig, ax = plt.subplots(figsize=(6, 4))
        rho = np.linspace(0.3, 5.4, 200)
        ax.plot(rho, weidmann_speed(rho), "k-", label="Weidmann (1993)")
        ax.fill_between(rho, np.maximum(weidmann_speed(rho) - 0.25, 0), weidmann_speed(rho) + 0.25, color="0.85", label="band +-0.25 m/s")
        for bidirectional, marker, label in ((False, "o", "sfmnn, unidirectional"), (True, "s", "sfmnn, bidirectional")):
            mine = [r for r in rows if r["bidirectional"] == bidirectional]
            ax.plot([r["density"] for r in mine], [r["speed"] for r in mine], marker, label=label)
        ax.set(xlabel="density in the measurement area (1/m^2, PedPy classic)", ylabel="mean speed (m/s)", xlim=(0, 5.5), ylim=(0, 2.0))
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(args.figure, dpi=120)
    if args.bottleneck_figure:
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.axhspan(1.4, 2.4, color="0.85", label="band 1.4-2.4")
        ax.axhline(SEYFRIED_SPECIFIC_FLOW, color="k", label="Seyfried et al. (2009): 1.9")
        for radius in {tuple(f["radius"]) for f in flows}:
            mine = [f for f in flows if tuple(f["radius"]) == radius]
            ax.plot([f["door"] for f in mine], [np.nan_to_num(f["specific_flow"]) for f in mine], "o-",
                    label=f"sfmnn, radii {radius[0]:g}-{radius[1]:g} m")
        ax.set(xlabel="door width (m)", ylabel="specific flow (1/(m s))", ylim=(0, 3))
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(args.bottleneck_figure, dpi=120)


if __name__ == "__main__":
    main()
