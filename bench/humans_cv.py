"""How far constant velocity strays from the humans' true future, per setting (docs/navigation.md "The humans").

    PYTHONPATH=src python bench/humans_cv.py [--episodes 20] [--crowd-episodes 5] [--json PATH]

For each human source and setting, in every episode (seeds 0, 1, ...) from 1 s to 12 s every 0.5 s:
each person present in the last two frames is extrapolated at the velocity of those two frames (what a
tracker's CV sees) and compared with `future(4.0, 0.1)`, the oracle, at 2 s and 4 s ahead. The robot
drives a straight line from its start to its goal at the setting's speed, blind (it matters only to
people who see it). Prints a Markdown table: people-samples, the mean and 90th percentile of CV's error
(m) at 2 s and 4 s, and the share of samples more than 0.5 m off at 2 s.
"""

import argparse
import json
import time

import numpy as np

HORIZON, DT = 4.0, 0.1
AT = {2.0: 19, 4.0: 39}  # s ahead -> index in future(4.0, 0.1)


def settings():
    from sfmnn.navigate.crowd_humans import CrowdHumans
    from sfmnn.navigate.navground_humans import NavgroundHumans

    rows = [(f"circle, {n} ORCA", lambda n=n: NavgroundHumans("circle", "orca", n, False, 1.0), 1.0) for n in (5, 10, 20)]
    rows += [
        ("circle-stop, 10 ORCA", lambda: NavgroundHumans("circle-stop", "orca", 10, False, 1.0), 1.0),
        ("circle-wander, 10 ORCA", lambda: NavgroundHumans("circle-wander", "orca", 10, False, 1.0), 1.0),
        ("circle, 10 HL", lambda: NavgroundHumans("circle", "hl", 10, False, 1.0), 1.0),
        ("circle, 10 SocialForce", lambda: NavgroundHumans("circle", "sfm", 10, False, 1.0), 1.0),
        ("cross, 10 ORCA", lambda: NavgroundHumans("cross", "orca", 10, False, 1.0), 1.0),
        ("corridor, 10 ORCA", lambda: NavgroundHumans("corridor", "orca", 10, False, 1.0), 1.0),
        ("circle, 20 ORCA, visible robot 1.0 m/s", lambda: NavgroundHumans("circle", "orca", 20, True, 1.0), 1.0),
        ("circle, 20 ORCA, visible robot 0.6 m/s", lambda: NavgroundHumans("circle", "orca", 20, True, 0.6), 0.6),
    ]
    crowd = [
        ("crowd corridor, 20", lambda: CrowdHumans("corridor", 20, False), 1.0),
        ("crowd crossing, 20", lambda: CrowdHumans("crossing", 20, False), 1.0),
        ("crowd crossing, 20, visible robot 0.6 m/s", lambda: CrowdHumans("crossing", 20, True, robot_speed=0.6), 0.6),
    ]
    return rows, crowd


def measure(make, speed: float, episodes: int) -> dict:
    errors = {t: [] for t in AT}
    humans = make()
    for seed in range(episodes):
        episode, last = humans.reset(seed)
        line = episode.robot_goal - episode.robot_start
        length = float(np.linalg.norm(line))
        u = line / length
        previous = None
        for k in range(1, 121):
            s = min(speed * DT * (k - 1), length)
            robot = (episode.robot_start + u * s, u * speed if s < length else np.zeros(2))
            previous, last = last, humans.step(*robot)
            if k < 10 or k % 5:
                continue
            future = humans.future(HORIZON, DT)
            for n, i in enumerate(last.ids):
                if i not in previous.ids:
                    continue
                v = (last.positions[n] - previous.positions[previous.ids.index(i)]) / DT
                for t, h in AT.items():
                    if np.isfinite(future[n, h]).all():
                        errors[t].append(float(np.linalg.norm(last.positions[n] + v * t - future[n, h])))
    e2, e4 = (np.array(errors[t]) for t in AT)
    return {"samples": len(e2), "mean_2s": e2.mean(), "p90_2s": np.quantile(e2, 0.9), "mean_4s": e4.mean(), "p90_4s": np.quantile(e4, 0.9),
            "off_2s": float((e2 > 0.5).mean())}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--crowd-episodes", type=int, default=5)
    parser.add_argument("--json")
    args = parser.parse_args()
    rows, crowd = settings()
    results = {}
    print("| setting | samples | CV error at 2 s, mean / p90 (m) | at 4 s, mean / p90 (m) | > 0.5 m off at 2 s |")
    print("|---|---|---|---|---|")
    for (name, make, speed), episodes in [(r, args.episodes) for r in rows] + [(r, args.crowd_episodes) for r in crowd]:
        start = time.perf_counter()
        r = measure(make, speed, episodes)
        r["episodes"], r["seconds"] = episodes, time.perf_counter() - start
        results[name] = r
        print(f"| {name} | {r['samples']} | {r['mean_2s']:.2f} / {r['p90_2s']:.2f} | {r['mean_4s']:.2f} / {r['p90_4s']:.2f} | "
              f"{100 * r['off_2s']:.0f} % |", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1, default=float)


if __name__ == "__main__":
    main()
