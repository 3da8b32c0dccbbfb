"""The evaluators as a public API (`sfmnn.evaluate_eth_ucy`, `sfmnn.evaluate_trajnet`; docs/evaluation.md):
one's own predictors scored on the ETH/UCY benchmark or TrajNet++ files next to the shipped columns.

A method is a function method(observed, dt, scene) -> future (sfmnn.experiments.benchmark.Method):
observed (N, 8, 2) m, the last 8 positions of N walkers, dt s apart, oldest first; dt in s; scene, the
ETH/UCY scene's name ("trajnet" on TrajNet++ files). It returns the positions (N, 12, 2) m at dt, 2 dt,
..., 12 dt s after the last observation, or, with K modes, (paths (N, K, 12, 2) m, probabilities (N, K)
summing to 1 over K), finite everywhere. A wrong shape or a NaN stops the evaluation with a one-line
InputError naming the method and the scene.
"""

from pathlib import Path

from sfmnn.data.eth_ucy import SCENES
from sfmnn.errors import InputError
from sfmnn.experiments.benchmark import Method, check_methods

SHIPPED = ("CV", "CA", "SFM-NN net1")  # the columns scored beside the user's by default
SHIPPED_TRAJNET = ("SFM-NN modes-3", "SFM-NN modes-20")  # trajnet only: trained on all five ETH/UCY scenes


def shipped_methods(names=SHIPPED, trajnet: bool = False) -> dict[str, Method]:
    """The shipped columns by name: "CV" (constant velocity), "CA" (constant acceleration), "SFM-NN net1"
    (the shipped net1 through the Predictor); on TrajNet++ also "SFM-NN modes-3" and "SFM-NN modes-20"
    (the shipped mode models, which saw every ETH/UCY scene: not for the ETH/UCY table)."""
    known = SHIPPED + (SHIPPED_TRAJNET if trajnet else ())
    names = (names,) if isinstance(names, str) else tuple(names)
    unknown = [n for n in names if n not in known]
    if unknown:
        raise InputError(f"unknown shipped column {unknown[0]!r}; choose from {', '.join(known)}")
    from sfmnn.experiments.table_methods import TableConfig, predictor_method, predictor_modes_method, table_methods
    from sfmnn.predict.predictor import Predictor

    base = table_methods(None, {}, TableConfig(learned=()))  # CV and CA
    out = {}
    for name in names:
        if name in base:
            out[name] = base[name]
        elif name == "SFM-NN net1":
            out[name] = predictor_method(Predictor.from_pretrained("net1"))
        else:
            out[name] = predictor_modes_method(Predictor.from_pretrained(name.removeprefix("SFM-NN ")))
    return out


def _columns(methods, shipped, trajnet: bool) -> dict[str, Method]:
    methods = {} if methods is None else methods
    if methods:
        check_methods(methods)
    shipped = (shipped,) if isinstance(shipped, str) else tuple(shipped)
    clash = [n for n in methods if n in shipped]
    if clash:
        raise InputError(f"method name {clash[0]!r} is a shipped column's: rename it, or leave it out of shipped=")
    columns = shipped_methods(shipped, trajnet) | methods
    check_methods(columns)  # neither methods nor shipped columns: nothing to score
    return columns


def evaluate_eth_ucy(data_dir=None, methods: dict[str, Method] | None = None, *, shipped=SHIPPED, protocol: str = "schoeller",
                     scenes=SCENES, eth_true_time: bool = False, progress=None) -> dict:
    """Score `methods` ({name: method}, the module docstring's signature) and the `shipped` columns on the
    ETH/UCY test windows of `scenes` (data_dir: the ETH/UCY folder; None: $SFMNN_DATA_DIR).

    protocol "schoeller" (windows with >= 2 future steps, scored where present: the paper's) or "sgan"
    (full 12-step futures). progress(k): told of k more (scene, method) pairs scored. Returns the
    result of sfmnn.experiments.benchmark.evaluate_eth_ucy: {"protocol", "units", "dt_s", "horizon_s",
    "observed_steps", "horizon_steps", "scenes": {scene: {method: {"ade", "fde", "n"}}}, "average":
    {method: {"ade", "fde"}}}, distances in m; markdown_table(result) lays it out as the paper's Table I.
    """
    from sfmnn.data.download import resolve_data_dir
    from sfmnn.data.eth_ucy import MIN_FUTURE_STEPS
    from sfmnn.experiments.benchmark import evaluate_eth_ucy as evaluate

    if protocol not in MIN_FUTURE_STEPS:
        raise InputError(f"protocol must be one of {', '.join(MIN_FUTURE_STEPS)}, got {protocol!r}")
    scenes = (scenes,) if isinstance(scenes, str) else tuple(scenes)
    unknown = [s for s in scenes if s not in SCENES]
    if unknown or not scenes:
        raise InputError(f"scenes must be some of {', '.join(SCENES)}, got {unknown[0] if unknown else 'none'!r}")
    folder = resolve_data_dir(data_dir)  # a missing folder is reported before any model loads
    return evaluate(folder, _columns(methods, shipped, trajnet=False), protocol=protocol, eth_true_time=eth_true_time,
                    scenes=scenes, progress=progress)


def evaluate_trajnet(data, methods: dict[str, Method] | None = None, *, shipped=SHIPPED, progress=None) -> dict:
    """Score `methods` and the `shipped` columns on TrajNet++ files: data is a .ndjson file or a folder of
    them (or what sfmnn.data.trajnet.read_trajnet returned). Each scene's last 12 frames are the future
    and the 8 before them the observation, of the primary pedestrian (row 0 of `observed`) and of every
    neighbour seen in all 8; dt = 1 / the scene's fps (0.4 s if none). progress(k): told of k more scenes
    scored. Returns sfmnn.experiments.trajnet.evaluate_trajnet's result ({"protocol", "units", "dt_s",
    ..., "files": {file: {method: metrics}}, "overall": {method: metrics}}; ade, fde in m of the primary)."""
    from sfmnn.experiments.trajnet import evaluate_trajnet as evaluate

    columns = _columns(methods, shipped, trajnet=True)
    if isinstance(data, (str, Path)):
        from sfmnn.data.trajnet import read_trajnet

        data = read_trajnet(Path(data))
    return evaluate(data, columns, progress=progress)


__all__ = ["SHIPPED", "evaluate_eth_ucy", "evaluate_trajnet", "shipped_methods"]
