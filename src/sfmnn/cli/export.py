"""sfmnn export: a crowd file's trajectories as CSV (id,t,x,y, what sfmnn predict reads), TrajNet++ or
ETH/UCY text (sfmnn.data.crowd_tracks). A model's ONNX graphs stay Python (sfmnn.predict.export)."""

from pathlib import Path

from sfmnn.cli.common import emit
from sfmnn.errors import InputError


def cmd_export(args) -> None:
    from sfmnn.data.crowd_tracks import write_tracks
    from sfmnn.files import check_writable, file_kind

    if not args.path.is_file():
        raise InputError(f"{args.path}: no such file")
    kind = file_kind(args.path)
    if kind in ("model", "modes", "social"):
        raise InputError(f"{args.path} is an sfmnn {kind} file: sfmnn export writes a crowd's trajectories; a model's ONNX "
                         "graphs are written from Python (sfmnn.predict.export.export_force, export_rollout)")
    if kind != "crowd":
        raise InputError(f"{args.path}: not a crowd file (sfmnn simulate crowd writes one)")
    from sfmnn.data.crowd import load_crowd

    crowd = load_crowd(args.path)
    check_writable(args.out)
    write_tracks(crowd, args.out, args.format)
    walkers = int(crowd.positions.shape[1])
    emit(args, {"path": str(args.out), "format": args.format, "walkers": walkers, "dt": crowd.dt},
         f"wrote {args.out}: {walkers} walkers' trajectories as {args.format} (every {crowd.dt:g} s)")


def add_commands(command) -> None:
    """export."""
    p = command("export", cmd_export, "write a crowd's trajectories as CSV (id,t,x,y), TrajNet++ (.ndjson) or ETH/UCY text")
    p.add_argument("path", type=Path, help="a crowd file (sfmnn simulate crowd)")
    p.add_argument("--format", choices=["csv", "trajnet", "eth"], required=True,
                   help="csv: id,t,x,y (sfmnn predict --input reads it); trajnet: TrajNet++ .ndjson; eth: 'frame id x y' text, frame = step")
    p.add_argument("--out", type=Path, required=True, help="output file")
