"""sfmnn data download|verify: the ETH/UCY benchmark files."""

import sys

from sfmnn.cli.common import Parser, emit


def cmd_data_download(args) -> None:
    from sfmnn.data.download import DEFAULT_BASE_URL, download, resolve_data_dir

    folder = resolve_data_dir(args.dir, must_exist=False)
    say = None if args.quiet or args.json else (lambda path, status: print(f"{status}: {path}", file=sys.stderr))
    result = download(folder, base_url=args.base_url or DEFAULT_BASE_URL, on_file=say)
    report = {"dir": str(folder), "downloaded": len(result.downloaded), "skipped": len(result.skipped),
              "bytes": result.bytes_downloaded}
    emit(args, report, f"{folder}: {report['downloaded']} files downloaded, {report['skipped']} already there and verified")


def cmd_data_verify(args) -> int:
    from sfmnn.data.download import resolve_data_dir, verify

    folder = resolve_data_dir(args.dir)
    problems = verify(folder)
    emit(args, {"dir": str(folder), "ok": not problems, "problems": problems},
          "\n".join(problems) if problems else f"{folder}: every ETH/UCY benchmark file present and verified")
    return 1 if problems else 0


def add_commands(command, sub) -> None:
    """data download, data verify."""
    data = sub.add_parser("data", help="get and check the ETH/UCY benchmark files", description="get and check the ETH/UCY benchmark files")
    data_sub = data.add_subparsers(dest="data_command", required=True, parser_class=Parser)

    def data_command(name, func, help_text):
        p = data_sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
        p.add_argument("--quiet", action="store_true", help="no progress output")
        p.add_argument("dataset", choices=["eth-ucy"], help="which dataset")
        p.add_argument("dir", nargs="?", help="data folder (default: $SFMNN_DATA_DIR)")
        p.set_defaults(func=func, command=f"data {name}")
        return p

    p = data_command("download", cmd_data_download, "download the ETH/UCY benchmark files, checksums verified")
    p.add_argument("--base-url", help="another source with the same layout (a mirror)")
    data_command("verify", cmd_data_verify, "check a data folder against the ETH/UCY checksums")
