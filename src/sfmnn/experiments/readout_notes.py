"""What a network's numbers mean, in words, for `sfmnn inspect` and the reproduce report (docs/networks.md):
v_d and tau are read separately from the weights, but a prediction feels only their combination, the
acceleration along the motion (v_d(s) - s) / tau; and Net2's validation MSE sits mostly at the waypoint
switches (`waypoint_switch_mse`)."""

import numpy as np

TAU_NOT_IDENTIFIED = 10.0  # s: a relaxation time this long is the read-out of a noise-trained net1, not a walker's
SWITCH_DEG = 5.0  # deg: e_d turning more than this from one sample to the next is a waypoint switch (it turns < 1 deg otherwise)
AFTER_SWITCH_S = 1.0  # s after a switch during which the window still holds the motion from before it


def along_acceleration(readout: dict) -> list[tuple[float, float]]:
    """(observed speed m/s, acceleration along the motion m/s^2) per speed of the read-out's curve."""
    curve = readout["curve"]
    return [(s, (v - s) / t) for s, v, t in zip(curve["speed"], curve["v_d"], curve["tau"])]


def readout_notes(readout: dict) -> list[str]:
    """One or two lines on how to read v_d and tau: the acceleration they make together, and, when tau is
    long or v_d negative, why that is not a walker walking backwards or taking minutes to speed up."""
    rows = along_acceleration(readout)[::3]
    lines = ["what a prediction feels is the acceleration along the motion (v_d(s) - s) / tau: "
             + ", ".join(f"{s:.1f}->{1000 * a:+.0f}" for s, a in rows) + " (observed speed m/s -> mm/s^2)"]
    if min(readout["curve"]["v_d"]) < 0 or (readout.get("tau") or 0) > TAU_NOT_IDENTIFIED:
        lines.append("v_d and tau are not identified one by one here (trained on noisy positions, tau stretches and v_d = tau x a small "
                     "speed term): a negative v_d is a gentle slowing down, not walking backwards (docs/networks.md, physical read-out)")
    return lines


def waypoint_switch_mse(model, dataset, within_s: float = AFTER_SWITCH_S) -> dict:
    """A Net2's validation MSE on a simulated dataset's validation runs, split at the waypoint switches
    (e_d turning by more than SWITCH_DEG between consecutive samples): {"mse", "mse_elsewhere" (target
    units), "share_samples", "share_error" (fractions of the samples within within_s s after a switch and
    of the squared error they carry), "within_s"}."""
    from sfmnn.data.synthetic import VAL
    from sfmnn.learn.features import dataset_samples

    s = dataset_samples(dataset, direction="goal", target=model.config.target)
    val = np.isin(s.run, dataset.runs(VAL))
    err = np.sum((np.asarray(model.predict(s.x)) - s.y) ** 2, axis=1) / 2  # per component, as the training MSE
    e_d = np.asarray(s.x.e_d)
    follows = np.r_[False, (s.run[1:] == s.run[:-1]) & (s.t[1:] == s.t[:-1] + 1)]  # sample i - 1 is the step before i
    cos = np.r_[1.0, np.sum(e_d[1:] * e_d[:-1], axis=1)]
    switch = follows & (cos < np.cos(np.radians(SWITCH_DEG)))
    # time since the run's last switch: the index of the latest switch at or before each sample, same run
    start = np.r_[True, ~follows[1:]]
    marks = np.where(switch | start, np.arange(len(err)), 0)
    last = np.maximum.accumulate(marks)
    after = switch[last] & ((s.t - s.t[last]) * dataset.dt < within_s - 1e-9)
    near = val & after
    return {"mse": float(err[val].mean()), "mse_elsewhere": float(err[val & ~after].mean()),
            "share_samples": float(near.sum() / val.sum()), "share_error": float(err[near].sum() / err[val].sum()), "within_s": within_s}


__all__ = ["SWITCH_DEG", "TAU_NOT_IDENTIFIED", "along_acceleration", "readout_notes", "waypoint_switch_mse"]
