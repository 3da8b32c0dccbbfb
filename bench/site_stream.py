"""Benchmark: `stream.predict` with site goals (issue 27): 20 people walking, a site of 12 destinations.

Each call: one tracker frame (`stream.update`) then `stream.predict()` with the site's destinations
as goal hypotheses (12 + "no known goal" per walker), the blend's covariance read. Reported: median,
p99 and max over the calls after a warm-up, beside the same loop without a site. Target on the
2-core machine (issue 26/27): p99 <= 5 ms for 20 people.

    .venv/bin/python bench/site_stream.py [--calls 2000] [--people 20] [--json PATH]
"""

import argparse
import json
import platform
import time

import numpy as np

from sfmnn.predict.predictor import Predictor
from sfmnn.predict.site import Site


def site_of(destinations: int) -> Site:
    """A site with `destinations` doors on a 20 m circle, each seen by 5 tracks."""
    site = Site(min_count=1, use_starts=False)
    for k in range(destinations):
        door = 20.0 * np.array([np.cos(2 * np.pi * k / destinations), np.sin(2 * np.pi * k / destinations)])
        for j in range(5):
            site.add_track([0.0, 10.0], [door * 0.5 + j * 0.01, door])
    return site


def run(predictor: Predictor, site: Site | None, people: int, calls: int) -> np.ndarray:
    """Latencies (calls,) s of update + predict + covariance."""
    rng = np.random.default_rng(0)
    heading = rng.uniform(0, 2 * np.pi, people)
    velocity = 1.2 * np.stack([np.cos(heading), np.sin(heading)], -1)
    start = rng.uniform(-5, 5, (people, 2))
    stream = predictor.stream(site=site)
    stream.warmup(people, goals=0)
    times = []
    for k in range(calls + 50):
        t = 0.1 * k
        pos = start + velocity * (10.0 - abs(t % 20.0 - 10.0)) + rng.normal(0, 0.03, (people, 2))  # back and forth, inside the site
        t_start = time.perf_counter()
        stream.update(t, list(range(people)), pos)
        pred = stream.predict()
        _ = pred.covariance
        times.append(time.perf_counter() - t_start)
    return np.asarray(times[50:])  # the first calls compile the site's shapes


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--people", type=int, default=20)
    ap.add_argument("--destinations", type=int, default=12)
    ap.add_argument("--json")
    args = ap.parse_args()
    predictor = Predictor.from_pretrained("net1")
    rows = {}
    for name, site in (("net1", None), (f"net1 + site ({args.destinations} destinations)", site_of(args.destinations))):
        lat = run(predictor, site, args.people, args.calls) * 1e3
        rows[name] = {"median_ms": float(np.median(lat)), "p99_ms": float(np.percentile(lat, 99)), "max_ms": float(lat.max())}
    print(f"stream.predict, {args.people} people, {args.calls} calls, {platform.processor() or platform.machine()}")
    print("| loop | median ms | p99 ms | max ms |\n|---|---|---|---|")
    for name, r in rows.items():
        print(f"| {name} | {r['median_ms']:.2f} | {r['p99_ms']:.2f} | {r['max_ms']:.2f} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
