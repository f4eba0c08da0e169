"""The root `dpl` command: dataset commands here, the rest as plug-ins.

Other packages (and third parties) add commands through the entry-point group
`dpl.commands` (name = "module:typer_app"); a plug-in is imported only when its
command runs, so `dpl info` never imports torch or mujoco.

Every DplError becomes one line on stderr and exit code 2; so do usage errors and
the file system's refusals (OSError: permissions, a full disk).
"""

from __future__ import annotations

import json
import os
import sys
import warnings
from importlib.metadata import entry_points
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.table import Table
from typer.exceptions import TyperException

from dpl_data.errors import DplError

app = typer.Typer(help="dpl: deep predictive learning from teleoperated demonstrations.",
                  no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False)
PLUGIN_GROUP = "dpl.commands"


def _console() -> Console:
    return Console(highlight=False)


def _human_bytes(size: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if size < 1024 or unit == "GiB":
            return f"{size:.0f} {unit}" if unit == "B" else f"{size:.1f} {unit}"
        size /= 1024
    return str(size)


@app.command()
def info(path: Annotated[Path, typer.Argument(help="a dataset directory or an episode .h5")],
         as_json: Annotated[bool, typer.Option("--json", help="print JSON for scripts")] = False) -> None:
    """What a dataset or episode holds: episodes, frames, rate, streams, positions, success, size."""
    from dpl_data.info import describe

    summary = describe(path)
    if as_json:
        typer.echo(json.dumps(summary, indent=2, default=str))
        return
    console = _console()
    head = Table(show_header=False, title=f"{summary['kind']}: {summary['path']}")
    for key in ("task", "rate_hz", "episodes", "frames", "duration_s", "success", "positions", "splits",
                "speeds", "partials"):
        if key in summary:
            head.add_row(key, str(summary[key]))
    if summary["kind"] == "episode":
        for key, value in summary["attrs"].items():
            if key not in ("task", "rate_hz", "scene"):
                head.add_row(key, str(value))
    for key, value in summary.get("extra", {}).items():
        head.add_row(key, json.dumps(value)[:80])
    head.add_row("size on disk", _human_bytes(summary["size_bytes"]))
    console.print(head)
    streams = Table(title="streams")
    for column in ("stream", "shape per frame", "dtype", "unit"):
        streams.add_column(column)
    for name, info_ in summary["streams"].items():
        streams.add_row(name, str(tuple(info_["shape"])), info_["dtype"], info_.get("unit", ""))
    console.print(streams)


@app.command()
def view(episode: Annotated[Path, typer.Argument(help="an episode .h5")],
         out: Annotated[Path, typer.Option("--out", help="the PNG to write")],
         columns: Annotated[int, typer.Option(help="frames per camera row")] = 8) -> None:
    """A contact sheet: camera frames over time, then plots of the numeric streams."""
    from dpl_data.contact_sheet import render_contact_sheet

    typer.echo(str(render_contact_sheet(episode, out, columns)))


@app.command()
def repair(dataset: Annotated[Path, typer.Argument(help="a dataset directory")],
           drop_partial: Annotated[bool, typer.Option("--drop-partial", help="delete partials, salvage none")] = False,
           ) -> None:
    """Salvage a killed writer's .partial into an episode (success=False), then rebuild dataset.json."""
    from dpl_data.repair import repair_dataset

    report = repair_dataset(dataset, drop_partial=drop_partial)
    for partial, episode, frames in report.salvaged:
        typer.echo(f"salvaged {partial} -> {episode} ({frames} frames, success=False)")
    for partial, why in report.dropped:
        typer.echo(f"dropped {partial}: {why}")
    typer.echo(f"manifest rebuilt: {report.episodes} episodes")


@app.command()
def convert(src: Annotated[Path, typer.Argument(help="dataset dir, episode .h5, .mcap file or dir of .mcap")],
            to: Annotated[str, typer.Option("--to", help="hdf5 | mcap | robomimic")],
            out: Annotated[Path, typer.Option("--out", help="destination (must not exist)")],
            jpeg_quality: Annotated[int | None, typer.Option(help="MCAP images as JPEG of this quality "
                                                                   "(default PNG, lossless)")] = None) -> None:
    """Convert between dpl HDF5, MCAP (Foxglove) and robomimic HDF5."""
    from rich.progress import Progress

    from dpl_data.convert import convert as run_convert

    # A progress bar only on a terminal: elsewhere rich leaves a blank line before any error.
    with Progress(transient=True, console=Console(stderr=True), disable=not sys.stderr.isatty()) as bar:
        task = bar.add_task(f"{src.name} -> {to}", total=None)
        report = run_convert(src, to, out, jpeg_quality=jpeg_quality,
                             progress=lambda done, total: bar.update(task, completed=done, total=total))
    for line in report.lines():
        typer.echo(line)


@app.command()
def segment(dataset: Annotated[Path | None, typer.Argument(help="a dataset directory (default: the one written "
                                                                "last under ./data or $DPL_DATA)")] = None,
            window: Annotated[int, typer.Option("--window", help="input window NX, in frames")] = 10,
            target_window: Annotated[int | None, typer.Option(help="target window NY, in frames (default NX)")] = None,
            stride: Annotated[int, typer.Option(help="frames between window starts")] = 1,
            target_offset: Annotated[int, typer.Option(help="frames the targets start after the inputs")] = 0,
            inputs: Annotated[str | None, typer.Option(help="input streams, comma-separated (default: "
                                                            "obs/human/palm,obs/human/elbow, else obs/joints)")] = None,
            targets: Annotated[str, typer.Option(help="target streams, comma-separated")] = "obs/joints",
            split: Annotated[str | None, typer.Option(help="only episodes of this split (default all)")] = None,
            normalize: Annotated[bool, typer.Option(help="min-max normalize over the training split")] = True,
            out_range: Annotated[str, typer.Option("--range", help="normalized range LOW,HIGH")] = "0,1",
            out: Annotated[Path, typer.Option("--out", help="the windows .h5 to write (must not exist)")] = ...,
            ) -> None:
    """Sliding windows as in paper 002, eq. (2): T - NX + 1 per episode at stride 1, normalized."""
    from dpl_data.data_root import dataset_or_latest
    from dpl_data.dataset import open_dataset
    from dpl_data.segment import default_streams, segment_to_file

    path, picked = dataset_or_latest(dataset)
    source = open_dataset(path)
    if picked:
        typer.echo(f"dataset: {path} (the one written last under the data root)")
    try:
        low, high = (float(v) for v in out_range.split(","))
    except ValueError:
        raise DplError(f"--range: {out_range!r} is not LOW,HIGH (e.g. 0,1 or -1,1)") from None
    default_inputs, _ = default_streams(source)
    report = segment_to_file(source, out, [s.strip() for s in inputs.split(",")] if inputs else default_inputs,
                             [s.strip() for s in targets.split(",")], window, target_window, stride,
                             target_offset, split, normalize, (low, high))
    typer.echo(f"wrote {report.out}: {report.windows} windows from {report.episodes} episodes, inputs "
               f"{report.input_width} wide, targets {report.target_width} wide"
               + (f"; normalization of {', '.join(report.fitted)} fitted on the training split and stored in "
                  f"{source.root / 'dataset.json'}" if report.fitted else ""))


# --- plug-ins -------------------------------------------------------------------------

def _plugins() -> dict[str, Any]:
    return {ep.name: ep for ep in entry_points(group=PLUGIN_GROUP)}


def _attach_plugins(argv: list[str]) -> None:
    """Load the plug-in named by argv[0]; list the others by name only (no import)."""
    plugins = _plugins()
    wanted = argv[0] if argv else None
    for name, ep in sorted(plugins.items()):
        if name == wanted:
            plugin = ep.load()
            commands = plugin.registered_commands
            if len(commands) == 1 and plugin.registered_callback is None and not plugin.registered_groups:
                # a one-command plug-in is that command: `dpl record --task towel`, not `dpl record record ...`
                app.command(name=name, help=commands[0].help)(commands[0].callback)
            else:
                app.add_typer(plugin, name=name)
        else:
            app.command(name=name, help=f"(run `dpl {name} --help`; from {ep.value.split(':')[0]})",
                        context_settings={"allow_extra_args": True, "ignore_unknown_options": True},
                        add_help_option=False)(_unloaded)


def _unloaded() -> None:  # only reached if a plug-in was not attached by name
    raise DplError("plug-in command not loaded")


def _one_line_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                     file: Any = None, line: str | None = None) -> None:
    print(f"dpl: warning: {message}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Console entry: run the app, turning DplError and usage errors into one line and exit code 2."""
    argv = list(sys.argv[1:] if argv is None else argv)
    warnings.showwarning = _one_line_warning  # a warning is one line too, not Python's two
    try:
        _attach_plugins(argv)
        command = typer.main.get_command(app)
        command.main(args=argv, prog_name="dpl", standalone_mode=False)
    except DplError as exc:
        print(f"dpl: error: {exc}", file=sys.stderr)
        return 2
    except typer.Exit as exc:
        return int(exc.exit_code or 0)
    except typer.Abort:
        print("dpl: aborted", file=sys.stderr)
        return 130
    except TyperException as exc:  # usage errors (typer vendors click; this is its public root)
        ctx = getattr(exc, "ctx", None)
        if type(exc).__name__ == "NoArgsIsHelpError" and ctx is not None:
            print(ctx.get_help())
            return 0
        print(f"dpl: error: {exc.format_message()}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("dpl: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # the file system said no (permissions, a full disk, a path gone): bad input, not a bug
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"dpl: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # a bug: still one line, with a way to see the traceback
        if os.environ.get("DPL_DEBUG"):
            raise
        print(f"dpl: internal error: {exc.__class__.__name__}: {exc} (set DPL_DEBUG=1 for the traceback)",
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
