"""The root CLI: commands do what the README says, and `dpl info` stays light."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from dpl_data.cli import main
from dpl_data.dataset import Dataset
from dpl_data.episode_writer import partial_path


def test_info_json_describes_the_dataset(synthetic_dataset, capsys):
    assert main(["info", str(synthetic_dataset.root), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["episodes"] == 3 and summary["frames"] == 90
    assert summary["positions"] == {"A": 1, "C": 1, "E": 1}
    assert summary["streams"]["obs/images/left"]["shape"] == [64, 64, 3]


def test_info_imports_neither_torch_nor_mujoco(synthetic_dataset):
    code = ("import sys\nfrom dpl_data.cli import main\n"
            f"assert main(['info', {str(synthetic_dataset.root)!r}]) == 0\n"
            "print(sorted(m for m in ('torch', 'mujoco') if m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip().splitlines()[-1] == "[]"


def test_view_writes_a_contact_sheet(synthetic_dataset, tmp_path, capsys):
    import matplotlib.image

    out = tmp_path / "sheet.png"
    assert main(["view", str(synthetic_dataset.root / "episodes" / "episode_000000.h5"), "--out", str(out)]) == 0
    image = matplotlib.image.imread(out)
    assert image.shape[0] > 300 and image.shape[1] > 600  # two camera rows and the stream plots


def test_repair_salvages_a_partial_and_says_so(synthetic_dataset, capsys):
    writer = synthetic_dataset.new_episode({"position": "C"}, block_frames=4)
    for i in range(10):
        writer.append({"obs/joints": np.full(8, i, np.float32), "obs/gripper": [0.0], "obs/ee_pos": [0, 0, i],
                       "action/joints": np.zeros(8), "action/gripper": [0.0],
                       "obs/images/left": np.zeros((64, 64, 3), np.uint8),
                       "obs/images/right": np.zeros((64, 64, 3), np.uint8)}, time=0.1 * i)
    writer.close()  # as if the recorder died: the flushed partial stays
    assert partial_path(writer.path).exists()
    assert main(["repair", str(synthetic_dataset.root)]) == 0
    out = capsys.readouterr().out
    assert "salvaged episodes/.episode_000003.h5.partial -> episodes/episode_000003.h5 (10 frames" in out
    entries = Dataset(synthetic_dataset.root).episodes
    assert len(entries) == 4 and entries[-1]["success"] is False and entries[-1]["source"] == "repair"


def test_help_lists_the_dataset_commands(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for command in ("info", "view", "repair", "convert"):
        assert command in out


def test_a_plugin_command_is_listed_without_import_and_loaded_when_run(monkeypatch, capsys):
    import typer

    from dpl_data import cli

    loaded = []
    plugin = typer.Typer()

    @plugin.command()
    def hello(name: str) -> None:
        print(f"hello {name}")

    class FakeEntryPoint:
        name, value = "greet", "fake_module:app"

        def load(self):
            loaded.append(True)
            return plugin

    monkeypatch.setattr(cli, "_plugins", lambda: {"greet": FakeEntryPoint()})
    monkeypatch.setattr(cli, "app", typer.Typer(no_args_is_help=True))
    cli.app.command()(cli.info)
    assert cli.main(["--help"]) == 0
    assert "greet" in capsys.readouterr().out and not loaded
    monkeypatch.setattr(cli, "app", typer.Typer(no_args_is_help=True))
    cli.app.command()(cli.info)
    assert cli.main(["greet", "world"]) == 0
    assert loaded and "hello world" in capsys.readouterr().out


def test_no_help_text_loses_a_bracketed_word_to_rich_markup():
    """typer renders help through rich, which takes "[m]" or "[frames]" for a style tag and drops it."""
    import typer
    from rich.markup import render

    from dpl_data.cli import PLUGIN_GROUP, _plugins, app

    def texts(command, path: str):  # a command of typer's vendored click
        yield path, command.help or ""
        for param in command.params:
            yield f"{path} {param.name}", getattr(param, "help", None) or ""
        for name, sub in getattr(command, "commands", {}).items():
            yield from texts(sub, f"{path} {name}")

    commands = {"dpl": typer.main.get_command(app)}
    commands |= {f"dpl {name}": typer.main.get_command(ep.load()) for name, ep in _plugins().items()}
    assert len(commands) > 5, PLUGIN_GROUP  # the plug-ins were found
    eaten = [(where, text) for path, command in commands.items() for where, text in texts(command, path)
             if render(text).plain != text]
    assert eaten == []
