"""`selos-companion`: the companion process, mission transfer, and run reports.

| command | what it does |
|---|---|
| `run --connect URL [--config F.yaml] [--params P.yaml] [--log RUN.mcap]` | follow the mission |
| `upload MISSION --connect URL` | send a QGC WPL 110 / `.plan` file to the autopilot |
| `download OUT --connect URL` | save the autopilot's mission (`.plan` by name, else WPL) |
| `report RUN.mcap [MORE.mcap ...] [--out DIR]` | figures and metrics from logs |

Exit codes (ARCHITECTURE.md): 0 success, 2 bad input (file, option, config, a mission the
vehicle refuses), 1 runtime failure (no autopilot, a transfer that times out), 130 if
interrupted during upload/download. `run` stops cleanly on SIGINT / SIGTERM (exit 0).
`companion.cliutil.run_main` maps exceptions to exit codes (one place, shared with
`selos-bridge`).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from companion.cliutil import Parser, run_main, stop_on_signals
from companion.errors import LinkError, MissionError

PROG = "selos-companion"
SIGNING_HELP = "MAVLink 2 signing: 64 hex digits, or a passphrase (SHA-256)"
#: `upload` / `download --deadline` default (s): mission_client.DEFAULT_DEADLINE_S, not
#: imported here so that `--help` does not load pymavlink.
DEFAULT_TRANSFER_DEADLINE_S = 60.0


def _err(text: str) -> None:
    print(f"{PROG}: {text}", file=sys.stderr, flush=True)


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0.0 < value < 1e6:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return value


def _http_address(text: str) -> str:
    """`--http [HOST:]PORT`, checked as `page.http` is (companion.settings)."""
    from companion.settings import parse_http_address

    try:
        parse_http_address(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def _system_id(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not 1 <= value <= 255:
        raise argparse.ArgumentTypeError(f"expected 1..255, got {value}")
    return value


# --- run ----------------------------------------------------------------------------------------


def timestamped_log_path(folder: Path, now_s: float | None = None) -> Path:
    """`companion.logs.rotation.timestamped_log_path` (here for the service's tests)."""
    from companion.logs.rotation import timestamped_log_path as named

    return named(folder, now_s)


def _log_config(config: Any, args: argparse.Namespace) -> Any:
    """The configuration's `log` section with the command line's `--log-*` options over it
    (checked as the file's keys are; ConfigError naming the option)."""
    from companion.errors import ConfigError

    log = config.log
    if args.log_no_raw:
        log = replace(log, raw_mavlink=False)
    for key in ("max_mb", "max_minutes", "keep"):
        value = getattr(args, f"log_{key}")
        if value is None:
            continue
        option = f"--log-{key.replace('_', '-')}"
        if args.log_dir is None:
            raise ConfigError(f"{option}: only with --log-dir")
        try:
            log = replace(log, **{key: value})
        except ValueError as exc:
            raise ConfigError(f"{option}: {exc}") from None
    return log


def _open_log(args: argparse.Namespace, log_config: Any, metadata: dict[str, str]) -> Any:
    """The run's log: one file (`--log`), rotated files in a folder (`--log-dir`), or None."""
    from companion.logs.rotation import BYTES_PER_MB, NS_PER_MINUTE, RotatingLog, Rotation
    from companion.logs.writer import LogWriter

    if args.log_dir is not None:
        minutes = log_config.max_minutes
        rotation = Rotation(
            max_bytes=round(log_config.max_mb * BYTES_PER_MB),
            max_span_ns=None if minutes is None else round(minutes * NS_PER_MINUTE),
            keep=log_config.keep,
        )
        return RotatingLog(args.log_dir, rotation, metadata=metadata, warn=_err)
    if args.log is not None:
        Path(args.log).parent.mkdir(parents=True, exist_ok=True)
        return LogWriter(args.log, metadata=metadata)
    return None


def _open_page(address: tuple[str, int] | None) -> Any:
    """The operator's page's server, serving (None without `--http` / `page.http`); its
    address said on stderr (the port the system chose for PORT 0)."""
    if address is None:
        return None
    from companion.run.webpage import PageServer

    server = PageServer(*address, warn=_err)
    server.start()
    _err(f"operator's page on {server.url}")
    return server


def _cmd_run(args: argparse.Namespace) -> int:
    from companion.mavlink.link import Link
    from companion.mavlink.messages import COMPANION_COMPONENT_ID
    from companion.run.pagestate import PageFeed
    from companion.run.params import ParamTable
    from companion.run.runner import Runner
    from companion.settings import load_companion_config, param_file_path

    config = load_companion_config(args.config)
    if args.connect_timeout is not None:
        config = replace(config, link=replace(config.link, connect_timeout_s=args.connect_timeout))
    config = replace(config, log=_log_config(config, args))
    if args.http is not None:
        config = replace(config, page=replace(config.page, http=args.http))
    params_path = param_file_path(args.config, args.params)
    params = ParamTable.load(config, params_path)
    config = params.config
    link = Link(
        args.connect,
        source_system=config.link.system_id or 1,
        source_component=COMPANION_COMPONENT_ID,
        signing_key=_signing_key(args),
    )
    log = page = None
    with stop_on_signals() as stop_requested:
        try:
            page = _open_page(config.page.address)
            log = _open_log(
                args,
                config.log,
                {
                    "source": "selos-companion run",
                    "connect": args.connect,
                    "config": str(args.config or ""),
                    "law": config.guidance.law.value,
                },
            )

            def status(fields: dict[str, Any]) -> None:
                print(json.dumps(fields, allow_nan=False), flush=True)

            runner = Runner(
                config,
                link,
                auto_engage=args.engage,
                log=log,
                report=lambda line: _err(line),
                status=status if args.status_json else None,
                params=params,
                page=None if page is None else PageFeed(page.publish),
            )
            link.set_raw_sink(runner.log_raw)
            if link.url != args.connect:  # udpin:HOST:0: say which port the system chose
                _err(f"listening on {link.url}")
            stats = runner.run(stop_requested)
        finally:
            link.set_raw_sink(None)
            if page is not None:
                page.close()
            if log is not None:
                log.close()
            link.close()
    _err(f"stopped: {stats.summary()}")
    return 0


# --- upload / download --------------------------------------------------------------------------


def _progress_printer(verb: str) -> Any:
    tty = sys.stderr.isatty()

    def show(done: int, total: int) -> None:
        if tty:
            end = "\n" if done == total else ""
            print(f"\r{PROG}: {verb} {done}/{total} items", end=end, file=sys.stderr, flush=True)
        elif done == total or done == 1:
            _err(f"{verb} {done}/{total} items")

    return show


def _signing_key(args: argparse.Namespace) -> bytes | None:
    from companion.typed_yaml import signing_key_from_text

    return None if args.signing_key is None else signing_key_from_text(args.signing_key)


def _transfer_config(args: argparse.Namespace) -> Any:
    from companion.errors import ConfigError
    from companion.mavlink.mission_client import TransferConfig

    try:
        return TransferConfig(deadline_s=args.deadline)
    except ValueError as exc:
        raise ConfigError(f"--deadline: {exc}") from None


def _open_gcs_link(args: argparse.Namespace) -> tuple[Any, Any]:
    from companion.mavlink.link import Link, wait_for_autopilot
    from companion.mavlink.messages import GCS_COMPONENT_ID

    link = Link(
        args.connect,
        source_system=args.system_id or 1,
        source_component=GCS_COMPONENT_ID,
        signing_key=_signing_key(args),
    )
    _err(f"waiting for an autopilot on {link.url} (up to {args.timeout:g} s)")
    try:
        beat = wait_for_autopilot(link, timeout_s=args.timeout, system_id=args.system_id)
    except BaseException:
        link.close()
        raise
    link.set_source_system(beat.system_id)
    return link, beat


def _cmd_upload(args: argparse.Namespace) -> int:
    from companion.mavlink.messages import GCS_COMPONENT_ID
    from companion.mavlink.mission_client import MissionUpload, run_transfer
    from companion.missions.files import read_mission
    from companion.run.engage import MissionPlan

    config = _transfer_config(args)
    mission = read_mission(args.mission)
    try:  # the companion's own check, about the mission's home (the autopilot's origin may differ)
        MissionPlan.from_mission(mission, mission.home.lat_deg, mission.home.lon_deg)
    except (MissionError, ValueError) as exc:
        _err(f"warning: selos-companion run will refuse this mission: {exc}")
    link, beat = _open_gcs_link(args)
    try:
        upload = MissionUpload(
            mission,
            own=(beat.system_id, GCS_COMPONENT_ID),
            target=(beat.system_id, beat.component_id),
            config=config,
            on_progress=_progress_printer("upload"),
        )
        run_transfer(link, upload)
    finally:
        link.close()
    ident = f" (mission id {upload.opaque_id})" if upload.opaque_id else ""
    _err(f"uploaded {mission.count} items from {args.mission} to autopilot {beat.system_id}{ident}")
    return 0


def _cmd_download(args: argparse.Namespace) -> int:
    from companion.mavlink.messages import GCS_COMPONENT_ID
    from companion.mavlink.mission_client import MissionDownload, run_transfer
    from companion.missions.files import write_mission

    config = _transfer_config(args)
    link, beat = _open_gcs_link(args)
    try:
        download = MissionDownload(
            own=(beat.system_id, GCS_COMPONENT_ID),
            target=(beat.system_id, beat.component_id),
            config=config,
            on_progress=_progress_printer("download"),
        )
        run_transfer(link, download)
    finally:
        link.close()
    if download.mission is None:
        raise LinkError(f"autopilot {beat.system_id} has no mission (MISSION_COUNT 0)")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    write_mission(args.out, download.mission)
    _err(f"downloaded {download.mission.count} items to {args.out}")
    return 0


# --- report -------------------------------------------------------------------------------------


def _cmd_report(args: argparse.Namespace) -> int:
    from companion.logs.report import format_metrics, make_report

    logs = [Path(p) for p in args.logs]
    out = Path(args.out) if args.out is not None else logs[0].parent
    result = make_report(logs, out, figures=not args.no_figures)
    for note in result.skipped:
        _err(f"note: {note}")
    if args.json and result.metrics is not None:
        print(json.dumps(result.metrics, allow_nan=False))
    elif result.metrics is not None:
        print(f"{', '.join(str(p) for p in logs)}:")
        print(format_metrics(result.metrics))
    if result.problem is not None:
        _err(f"no metrics: {result.problem}")
    if result.segments > 1:
        _err(f"note: {result.segments} missions in the log; metrics are the last one's")
    for path in result.figures:
        _err(f"wrote {path}")
    if result.metrics_path is not None:
        _err(f"wrote {result.metrics_path}")
    # No metrics (a bridge log of a GUIDED run alone has no guidance to measure from): the
    # figures are written, but a script asking for metrics must not read success.
    return 0 if result.metrics is not None else 1


# --- parser -------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog=PROG, description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("run", help="follow the autopilot's mission with SELOS guidance")
    p.add_argument("--connect", required=True, metavar="URL", help="e.g. udpout:127.0.0.1:14551")
    p.add_argument("--config", metavar="FILE.yaml", help="companion configuration")
    p.add_argument(
        "--params",
        metavar="FILE.yaml",
        help="where parameters set over MAVLink are kept (default: beside --config, "
        "NAME.params.yaml)",
    )
    logs = p.add_mutually_exclusive_group()
    logs.add_argument("--log", metavar="RUN.mcap", help="write an MCAP log")
    logs.add_argument(
        "--log-dir",
        metavar="DIR",
        help="write the MCAP log into DIR as files named by their start time, closed at "
        "--log-max-mb or after --log-max-minutes, the newest --log-keep kept (for services)",
    )
    p.add_argument(
        "--log-max-mb", type=float, metavar="MB",
        help="--log-dir: begin a new file at this size (default: log.max_mb, 64)",
    )  # fmt: skip
    p.add_argument(
        "--log-max-minutes", type=float, metavar="MIN",
        help="--log-dir: ... or after this much log time (default: log.max_minutes, 30)",
    )  # fmt: skip
    p.add_argument(
        "--log-keep", type=int, metavar="N",
        help="--log-dir: delete the folder's oldest logs beyond N (default: log.keep, 48)",
    )  # fmt: skip
    p.add_argument(
        "--log-no-raw", action="store_true",
        help="a lighter log: no /mavlink/raw frames (log.raw_mavlink: false)",
    )  # fmt: skip
    p.add_argument(
        "--engage", action="store_true", help="request GUIDED and arm (once per autopilot boot)"
    )
    p.add_argument(
        "--connect-timeout", type=_positive_float, metavar="S", help="seconds to find the autopilot"
    )
    p.add_argument(
        "--status-json", action="store_true", help="print progress as JSON lines on stdout"
    )
    p.add_argument(
        "--http", type=_http_address, metavar="[HOST:]PORT",
        help="serve the operator's page on PORT (HOST default 0.0.0.0, every interface; "
        "PORT 0: the system picks one and it is said); page.http in the configuration",
    )  # fmt: skip
    p.add_argument("--signing-key", metavar="KEY", help=SIGNING_HELP)
    p.set_defaults(func=_cmd_run)

    for name, helptext, arg, argname in (
        ("upload", "send a mission file to the autopilot", "mission", "MISSION"),
        ("download", "save the autopilot's mission to a file", "out", "OUT"),
    ):
        p = sub.add_parser(name, help=helptext)
        p.add_argument(arg, metavar=argname, help="QGC WPL 110 file, or .plan")
        p.add_argument(
            "--connect", required=True, metavar="URL", help="e.g. udpout:127.0.0.1:14550"
        )
        p.add_argument(
            "--timeout", type=_positive_float, default=10.0, metavar="S",
            help="seconds to find the autopilot (default 10)",
        )  # fmt: skip
        p.add_argument(
            "--deadline", type=_positive_float, default=DEFAULT_TRANSFER_DEADLINE_S, metavar="S",
            help="give up the transfer after S seconds in all; each message is resent after "
            "the protocol's timeout until then (default 60)",
        )  # fmt: skip
        p.add_argument("--signing-key", metavar="KEY", help=SIGNING_HELP)
        p.add_argument(
            "--system-id",
            type=_system_id,
            metavar="ID",
            help="the vehicle's sysid (default: first heard)",
        )
        p.set_defaults(func=_cmd_upload if name == "upload" else _cmd_download)

    p = sub.add_parser("report", help="figures and metrics from MCAP logs")
    p.add_argument("logs", nargs="+", metavar="RUN.mcap", help="companion, bridge or offline logs")
    p.add_argument("--out", metavar="DIR", help="output folder (default: the first log's)")
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    p.add_argument("--no-figures", action="store_true", help="metrics only")
    p.set_defaults(func=_cmd_report)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    return run_main(PROG, build_parser, argv)


if __name__ == "__main__":
    sys.exit(main())
