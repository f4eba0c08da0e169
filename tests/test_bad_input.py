"""The bad-input corpus: each gives one line on stderr, exit code 2, and leaves every file as it was."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import struct
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest

from dpl_data.cli import main
from dpl_data.dataset import Dataset
from tests.conftest import tree_hashes


def raw_episode(path: Path, streams: dict[str, np.ndarray]) -> Path:
    """An episode written with bare h5py, so it can break the contract on purpose."""
    with h5py.File(path, "w") as f:
        f.attrs.update({"dpl_format": 1, "task": "towel", "rate_hz": 10.0, "created": "2026-01-01T00:00:00"})
        for name, values in streams.items():
            f.create_dataset(name, data=values)
    return path


def good_streams(frames: int = 5) -> dict[str, np.ndarray]:
    return {"time": np.arange(frames) * 0.1, "obs/joints": np.zeros((frames, 3), np.float32)}


def run_cli(capsys, args: list[str]) -> tuple[int, str]:
    code = main([str(a) for a in args])
    return code, capsys.readouterr().err


def assert_refused(capsys, args, watched: list[Path], must_not_exist: Path | None = None, match: str = ""):
    before = {str(p): tree_hashes(p) for p in watched if p.exists()}
    code, err = run_cli(capsys, args)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("dpl: error: "), err
    assert err == lines[0] + "\n", repr(err)  # nothing before or after the line, not even a blank one
    assert "Traceback" not in err
    assert match.lower() in lines[0].lower(), lines[0]
    assert {str(p): tree_hashes(p) for p in watched if p.exists()} == before
    if must_not_exist is not None:
        assert not must_not_exist.exists()
    return lines[0]


def test_truncated_h5(tmp_path, capsys, synthetic_dataset):
    src = synthetic_dataset.root / "episodes" / "episode_000000.h5"
    bad = tmp_path / "truncated.h5"
    bad.write_bytes(src.read_bytes()[: src.stat().st_size // 3])
    assert_refused(capsys, ["info", bad], [bad], match="truncated.h5")
    assert_refused(capsys, ["view", bad, "--out", tmp_path / "x.png"], [bad], tmp_path / "x.png", match="truncated")


def test_wrong_dtype(tmp_path, capsys):
    streams = good_streams()
    streams["obs/joints"] = streams["obs/joints"].astype(np.float64)
    bad = raw_episode(tmp_path / "dtype.h5", streams)
    assert_refused(capsys, ["info", bad], [bad], match="dtype float64")


def test_mismatched_lengths(tmp_path, capsys):
    streams = good_streams()
    streams["obs/joints"] = streams["obs/joints"][:3]
    bad = raw_episode(tmp_path / "lengths.h5", streams)
    assert_refused(capsys, ["info", bad], [bad], match="3 frames, but time has 5")


def test_nan_in_a_stream(tmp_path, capsys):
    streams = good_streams()
    streams["obs/joints"][2, 1] = np.nan
    bad = raw_episode(tmp_path / "nan.h5", streams)
    assert_refused(capsys, ["info", bad], [bad], match="NaN")


def test_missing_streams(tmp_path, capsys):
    bad = raw_episode(tmp_path / "notime.h5", {"obs/joints": np.zeros((4, 3), np.float32)})
    assert_refused(capsys, ["info", bad], [bad], match="missing stream 'time'")


def test_missing_stream_in_one_episode_of_a_dataset(tmp_path, capsys, synthetic_dataset):
    path = synthetic_dataset.root / "episodes" / "episode_000003.h5"
    raw_episode(path, good_streams())
    (synthetic_dataset.root / "dataset.json").unlink()
    assert_refused(capsys, ["repair", synthetic_dataset.root], [synthetic_dataset.root],
                   match="streams differ")


def test_empty_dataset(tmp_path, capsys):
    empty = Dataset.create(tmp_path / "empty", "towel", 10.0).root
    out = tmp_path / "out"
    assert_refused(capsys, ["convert", empty, "--to", "mcap", "--out", out], [empty], out, match="no episodes")


def test_not_a_dataset(tmp_path, capsys):
    folder = tmp_path / "folder"
    folder.mkdir()
    assert_refused(capsys, ["info", folder], [folder], match="not a dataset")


def test_unknown_to(tmp_path, capsys, synthetic_dataset):
    out = tmp_path / "out"
    assert_refused(capsys, ["convert", synthetic_dataset.root, "--to", "parquet", "--out", out],
                   [synthetic_dataset.root], out, match="parquet")


def test_missing_path(tmp_path, capsys):
    missing = tmp_path / "nope"
    assert_refused(capsys, ["info", missing], [], match="nope")
    assert_refused(capsys, ["convert", missing, "--to", "mcap", "--out", tmp_path / "o"], [], tmp_path / "o",
                   match="nope")
    assert_refused(capsys, ["repair", missing], [], match="nope")


def test_truncated_mcap(tmp_path, capsys, synthetic_dataset):
    mcap_dir = tmp_path / "mcap"
    code, err = run_cli(capsys, ["convert", synthetic_dataset.root, "--to", "mcap", "--out", mcap_dir])
    assert code == 0, err
    good = sorted(mcap_dir.glob("*.mcap"))[0]
    bad = tmp_path / "truncated.mcap"
    bad.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    out = tmp_path / "back"
    assert_refused(capsys, ["convert", bad, "--to", "hdf5", "--out", out], [bad], out, match="truncated.mcap")


def test_corrupt_manifest(tmp_path, capsys, synthetic_dataset):
    (synthetic_dataset.root / "dataset.json").write_text("{ not json")
    assert_refused(capsys, ["info", synthetic_dataset.root], [synthetic_dataset.root], match="manifest")


def test_existing_destination_is_not_overwritten(tmp_path, capsys, synthetic_dataset):
    out = tmp_path / "taken"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    assert_refused(capsys, ["convert", synthetic_dataset.root, "--to", "mcap", "--out", out],
                   [synthetic_dataset.root, out], match="taken")


def test_the_installed_command_prints_one_line_and_exits_2(tmp_path):
    dpl = shutil.which("dpl", path=str(Path(sys.executable).parent))
    assert dpl is not None
    result = subprocess.run([dpl, "info", str(tmp_path / "missing.h5")], capture_output=True, text=True)
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0 and "missing.h5" in result.stderr


# --- the classes of issue 11: each checked at one place, each with several cases ---------------------------


def snapshot(root: Path) -> dict[str, str]:
    """Every path below `root` with its kind and content hash (links not followed): nothing written, nothing
    changed, means an equal snapshot."""
    out: dict[str, str] = {}
    for path in sorted(root.rglob("*")):
        rel = str(path.relative_to(root))
        if path.is_symlink():
            out[rel] = "link -> " + os.readlink(path)
        elif path.is_dir():
            out[rel] = "dir"
        elif path.is_file():
            out[rel] = hashlib.sha256(path.read_bytes()).hexdigest()
        else:
            out[rel] = "special"
    return out


def assert_refused_in(tmp_path: Path, capsys, args, match: str = "") -> str:
    """assert_refused, and nothing below tmp_path (inputs and would-be outputs alike) written or changed."""
    before = snapshot(tmp_path)
    line = assert_refused(capsys, args, [], match=match)
    assert snapshot(tmp_path) == before
    return line


def edit_manifest(root: Path, change) -> None:
    path = root / "dataset.json"
    manifest = json.loads(path.read_text())
    change(manifest)
    path.write_text(json.dumps(manifest))


@pytest.mark.parametrize("change, match", [
    (lambda m: m["episodes"][0].update(length="thirty"), "length"),
    (lambda m: m["episodes"][1].update(length=-3), "length"),
    (lambda m: m["episodes"][0].update(speed="fast"), "speed"),
    (lambda m: m.update(rate_hz="ten"), "rate_hz"),
    (lambda m: m.update(rate_hz=float("nan")), "rate_hz"),
    (lambda m: m.pop("task"), "task"),
    (lambda m: m.update(streams=["obs/joints"]), "streams"),
    (lambda m: m["streams"]["obs/joints"].update(shape="8"), "shape"),
    (lambda m: m["episodes"][2].update(success="yes"), "success"),
    (lambda m: m["episodes"][0].update(split=3), "split"),
    (lambda m: m["episodes"].append("episodes/episode_000009.h5"), "episodes[3]"),
    (lambda m: m["episodes"][0].update(file="episodes/../../elsewhere.h5"), "leaves the dataset"),
], ids=["length-text", "length-negative", "speed-text", "rate-text", "rate-nan", "task-absent", "streams-list",
        "shape-text", "success-text", "split-number", "entry-not-object", "path-escapes"])
def test_a_manifest_field_of_the_wrong_type_is_refused_before_anything_is_printed(
        tmp_path, capsys, synthetic_dataset, change, match):
    edit_manifest(synthetic_dataset.root, change)
    root = synthetic_dataset.root
    assert_refused_in(tmp_path, capsys, ["info", root], match=match)
    assert_refused_in(tmp_path, capsys, ["convert", root, "--to", "mcap", "--out", tmp_path / "out"], match=match)


def test_deeply_nested_json_in_a_manifest_is_refused(tmp_path, capsys, synthetic_dataset):
    manifest = synthetic_dataset.root / "dataset.json"
    manifest.write_text('{"dpl_dataset": 1, "task": "towel", "stereo": ' + "[" * 100_000 + "]" * 100_000 + "}")
    assert_refused_in(tmp_path, capsys, ["info", synthetic_dataset.root], match="manifest")


def test_a_manifest_that_is_a_directory_is_refused(tmp_path, capsys, synthetic_dataset):
    manifest = synthetic_dataset.root / "dataset.json"
    manifest.unlink()
    manifest.mkdir()
    for args in (["info", synthetic_dataset.root], ["repair", synthetic_dataset.root],
                 ["convert", synthetic_dataset.root, "--to", "mcap", "--out", tmp_path / "out"]):
        assert_refused_in(tmp_path, capsys, args, match="dataset.json")


def huge_episode(path: Path, frames: int = 2**31) -> Path:
    """An episode that declares `frames` frames (chunked, never written: the file stays a few KB)."""
    with h5py.File(path, "w") as f:
        f.attrs.update({"dpl_format": 1, "task": "towel", "rate_hz": 10.0, "created": "2026-01-01T00:00:00"})
        f.create_dataset("time", shape=(frames,), dtype=np.float64, chunks=(1024,))
        f.create_dataset("obs/joints", shape=(frames, 8), dtype=np.float32, chunks=(1024, 8))
        f.create_dataset("obs/images/left", shape=(frames, 64, 64, 3), dtype=np.uint8, chunks=(16, 64, 64, 3))
    return path


def test_an_episode_declaring_more_frames_than_its_file_holds_is_refused_without_allocating(tmp_path, capsys):
    bad = huge_episode(tmp_path / "huge.h5")
    assert bad.stat().st_size < 100_000
    for args in (["info", bad], ["view", bad, "--out", tmp_path / "x.png"],
                 ["convert", bad, "--to", "mcap", "--out", tmp_path / "m"],
                 ["convert", bad, "--to", "robomimic", "--out", tmp_path / "r.hdf5"]):
        assert_refused_in(tmp_path, capsys, args, match="holds")


def test_a_huge_partial_is_dropped_by_repair_without_allocating(tmp_path, capsys, synthetic_dataset):
    huge_episode(synthetic_dataset.root / "episodes" / ".episode_000003.h5.partial")
    code, err = run_cli(capsys, ["repair", synthetic_dataset.root])
    assert code == 0, err
    assert not list((synthetic_dataset.root / "episodes").glob(".*"))
    assert len(Dataset(synthetic_dataset.root).episodes) == 3


@pytest.mark.parametrize("time, match", [
    (np.zeros(0), "no frames"),
    (np.array([0.0, 0.1, 0.1, 0.3]), "time must increase"),
    (np.array([0.0, 0.2, 0.1, 0.3]), "time must increase"),
], ids=["zero-frames", "time-repeats", "time-decreases"])
def test_every_reader_holds_the_episode_contract(tmp_path, capsys, time, match):
    streams = {"time": time, "obs/joints": np.zeros((len(time), 3), np.float32),
               "action/joints": np.zeros((len(time), 3), np.float32)}
    bad = raw_episode(tmp_path / "bad.h5", streams)
    for args in (["info", bad], ["view", bad, "--out", tmp_path / "x.png"],
                 ["convert", bad, "--to", "mcap", "--out", tmp_path / "m"],
                 ["convert", bad, "--to", "robomimic", "--out", tmp_path / "r.hdf5"],
                 ["convert", bad, "--to", "hdf5", "--out", tmp_path / "h"]):
        assert_refused_in(tmp_path, capsys, args, match=match)


def run_installed(args: list, timeout: float = 60) -> subprocess.CompletedProcess:
    dpl = shutil.which("dpl", path=str(Path(sys.executable).parent))
    assert dpl is not None
    return subprocess.run([dpl, *map(str, args)], capture_output=True, text=True, timeout=timeout)


def test_a_fifo_is_refused_instead_of_read(tmp_path, synthetic_dataset):
    """A FIFO blocks whoever opens it: each command refuses it by its kind, within the timeout."""
    fifo_h5, fifo_mcap, fifo_dir = tmp_path / "pipe.h5", tmp_path / "pipe.mcap", tmp_path / "fifo_ds"
    os.mkfifo(fifo_h5)
    os.mkfifo(fifo_mcap)
    shutil.copytree(synthetic_dataset.root, fifo_dir)
    (fifo_dir / "dataset.json").unlink()
    os.mkfifo(fifo_dir / "dataset.json")
    in_episodes = synthetic_dataset.root / "episodes" / "episode_000001.h5"
    in_episodes.unlink()
    os.mkfifo(in_episodes)
    before = snapshot(tmp_path)
    for args in (["info", fifo_h5], ["view", fifo_h5, "--out", tmp_path / "x.png"],
                 ["convert", fifo_h5, "--to", "mcap", "--out", tmp_path / "m"],
                 ["convert", fifo_mcap, "--to", "hdf5", "--out", tmp_path / "h"],
                 ["info", fifo_dir], ["repair", fifo_dir],
                 ["convert", synthetic_dataset.root, "--to", "mcap", "--out", tmp_path / "m"],
                 ["repair", synthetic_dataset.root]):
        result = run_installed(args, timeout=30)
        assert result.returncode == 2, (args, result.stderr)
        assert result.stderr.count("\n") == 1 and "not a regular file" in result.stderr, (args, result.stderr)
        assert snapshot(tmp_path) == before


def jpeg_claiming(height: int, width: int) -> bytes:
    """A real 8x8 JPEG whose frame header (SOF0) claims height x width pixels."""
    ok, buffer = cv2.imencode(".jpg", np.zeros((8, 8, 3), np.uint8))
    data = bytearray(buffer.tobytes())
    sof = data.index(b"\xff\xc0")
    data[sof + 5:sof + 9] = struct.pack(">HH", height, width)
    return bytes(data)


def test_a_jpeg_bomb_in_an_mcap_is_refused_from_its_header(tmp_path, capsys, synthetic_dataset, monkeypatch):
    from dpl_data import mcap_export

    monkeypatch.setattr(mcap_export, "_encode_image", lambda rgb, q: (jpeg_claiming(30000, 30000), "jpeg"))
    code, err = run_cli(capsys, ["convert", synthetic_dataset.root, "--to", "mcap", "--out", tmp_path / "mcap",
                                 "--jpeg-quality", "90"])
    assert code == 0, err
    bomb = sorted((tmp_path / "mcap").glob("*.mcap"))[0]
    started = time.perf_counter()
    assert_refused_in(tmp_path, capsys, ["convert", bomb, "--to", "hdf5", "--out", tmp_path / "back"],
                      match="30000x30000")
    assert time.perf_counter() - started < 5.0  # decoding it took 16 s and 5 GiB


def test_the_jpeg_header_reader_finds_the_size_of_real_jpegs():
    from dpl_data.image_headers import jpeg_size

    for shape in ((40, 65, 3), (1, 1, 3), (480, 640, 3)):
        for flags in ([cv2.IMWRITE_JPEG_QUALITY, 90], [cv2.IMWRITE_JPEG_PROGRESSIVE, 1]):
            ok, buffer = cv2.imencode(".jpg", np.zeros(shape, np.uint8), flags)
            assert jpeg_size(buffer.tobytes()) == shape[:2]
    assert jpeg_size(jpeg_claiming(30000, 123)) == (30000, 123)
    assert jpeg_size(b"\xff\xd8\xff") is None and jpeg_size(b"not a jpeg") is None


def test_an_output_inside_its_input_is_refused(tmp_path, capsys, synthetic_dataset):
    root = synthetic_dataset.root
    for args in (["convert", root, "--to", "mcap", "--out", root / "mcap"],
                 ["convert", root, "--to", "hdf5", "--out", root / "episodes" / "copy"],
                 ["convert", root, "--to", "robomimic", "--out", root / "rm.hdf5"]):
        assert_refused_in(tmp_path, capsys, args, match="inside")


def test_repair_refuses_an_episode_that_links_outside_the_dataset(tmp_path, capsys, synthetic_dataset):
    outside = tmp_path / "outside.h5"
    shutil.copy(synthetic_dataset.root / "episodes" / "episode_000000.h5", outside)
    (synthetic_dataset.root / "episodes" / "episode_000007.h5").symlink_to(outside)
    assert_refused_in(tmp_path, capsys, ["repair", synthetic_dataset.root], match="outside the dataset")


def test_an_output_that_is_a_dangling_symlink_is_refused(tmp_path, capsys, synthetic_dataset):
    for name in ("mcap", "rm.hdf5", "sheet.png"):
        (tmp_path / name).symlink_to(tmp_path / "nowhere" / name)
    episode = synthetic_dataset.root / "episodes" / "episode_000000.h5"
    for args in (["convert", synthetic_dataset.root, "--to", "mcap", "--out", tmp_path / "mcap"],
                 ["convert", synthetic_dataset.root, "--to", "robomimic", "--out", tmp_path / "rm.hdf5"],
                 ["view", episode, "--out", tmp_path / "sheet.png"]):
        assert_refused_in(tmp_path, capsys, args, match="symlink")


@contextlib.contextmanager
def read_only(root: Path):
    """`root` and its subdirectories unwritable: by mode for a normal user; for root (whom modes do not stop)
    by the immutable flag, or the test is skipped where chattr is not allowed (no CAP_LINUX_IMMUTABLE)."""
    folders = [root, *(p for p in root.rglob("*") if p.is_dir())]
    if os.geteuid() != 0:
        for folder in folders:
            folder.chmod(0o555)
        try:
            yield
        finally:
            for folder in folders:
                folder.chmod(0o755)
        return
    done = []
    try:
        for folder in folders:
            if subprocess.run(["chattr", "+i", str(folder)], capture_output=True).returncode != 0:
                pytest.skip("running as root where chattr +i is not allowed: cannot make a directory read-only")
            done.append(folder)
        yield
    finally:
        for folder in done:
            subprocess.run(["chattr", "-i", str(folder)], check=True)


def test_a_dataset_without_write_permission_is_refused(tmp_path, capsys, synthetic_dataset):
    """Read-only for everyone, root included: an immutable directory where chattr works, else a non-root user."""
    root = synthetic_dataset.root
    (root / "episodes" / ".episode_000003.h5.partial").write_bytes(b"")
    with read_only(root):
        assert_refused_in(tmp_path, capsys, ["repair", root], match="not writable")
    locked = tmp_path / "locked"
    locked.mkdir()
    with read_only(locked):
        for args in (["convert", root, "--to", "mcap", "--out", locked / "m"],
                     ["convert", root, "--to", "hdf5", "--out", locked / "h"],
                     ["convert", root, "--to", "robomimic", "--out", locked / "r.hdf5"]):
            assert_refused_in(tmp_path, capsys, args, match="locked")


def rewrite_mcap(src: Path, dst: Path, metadata=lambda name, m: m, message=lambda topic, data: data,
                 schema=lambda name, data: data) -> Path:
    """Copy an MCAP record by record, letting `metadata` and `message` change what is copied."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    with open(src, "rb") as f, open(dst, "wb") as out:
        reader = make_reader(f)
        summary = reader.get_summary()
        writer = Writer(out, compression=CompressionType.ZSTD)
        writer.start()
        for m in reader.iter_metadata():
            writer.add_metadata(m.name, metadata(m.name, dict(m.metadata)))
        schemas = {sid: writer.register_schema(s.name, s.encoding, schema(s.name, s.data))
                   for sid, s in summary.schemas.items()}
        channels = {cid: writer.register_channel(c.topic, c.message_encoding, schemas[c.schema_id], c.metadata)
                    for cid, c in summary.channels.items()}
        for _, channel, msg in reader.iter_messages(log_time_order=False):
            writer.add_message(channels[channel.id], msg.log_time, message(channel.topic, msg.data), msg.publish_time)
        writer.finish()
    return dst


NESTED = "[" * 100_000 + "]" * 100_000


@pytest.mark.parametrize("where", ["stream metadata", "episode metadata", "message"])
def test_deeply_nested_json_in_an_mcap_is_refused(tmp_path, capsys, synthetic_dataset, where):
    code, err = run_cli(capsys, ["convert", synthetic_dataset.root, "--to", "mcap", "--out", tmp_path / "mcap"])
    assert code == 0, err
    good = sorted((tmp_path / "mcap").glob("*.mcap"))[0]
    if where == "stream metadata":
        bad = rewrite_mcap(good, tmp_path / "bad.mcap",
                           metadata=lambda name, m: {**m, "obs/joints": NESTED} if name == "dpl_streams" else m)
    elif where == "episode metadata":
        bad = rewrite_mcap(good, tmp_path / "bad.mcap",
                           metadata=lambda name, m: {**m, "seed": NESTED} if name == "dpl_episode" else m)
    else:
        bad = rewrite_mcap(good, tmp_path / "bad.mcap",
                           message=lambda topic, data: NESTED.encode() if topic == "/time" else data)
    assert_refused_in(tmp_path, capsys, ["convert", bad, "--to", "hdf5", "--out", tmp_path / "back"], match="bad.mcap")


def damaged_metadata(src: Path, dst: Path) -> Path:
    """A copy of `src` with one byte of the last object header (a dataset's) changed: its checksum fails."""
    data = bytearray(src.read_bytes())
    header = data.rindex(b"OHDR")
    data[header + 8] ^= 0xFF
    dst.write_bytes(bytes(data))
    return dst


def test_damaged_hdf5_metadata_is_one_line_for_every_reader(tmp_path, capsys, synthetic_dataset):
    """What h5py raises on damaged metadata (RuntimeError, KeyError, ...) is a corrupt file, not a bug."""
    bad = damaged_metadata(synthetic_dataset.root / "episodes" / "episode_000000.h5", tmp_path / "damaged.h5")
    for args in (["info", bad], ["view", bad, "--out", tmp_path / "x.png"],
                 ["convert", bad, "--to", "mcap", "--out", tmp_path / "m"],
                 ["convert", bad, "--to", "robomimic", "--out", tmp_path / "r.hdf5"]):
        assert_refused_in(tmp_path, capsys, args, match="damaged.h5")


def test_repair_drops_a_damaged_partial_at_once(tmp_path, capsys, synthetic_dataset):
    """A SWMR reader retries each failed metadata checksum (100 times, backing off): repair reads once."""
    import subprocess as sp

    partial = synthetic_dataset.root / "episodes" / ".episode_000003.h5.partial"
    writer_code = textwrap.dedent("""
        import os, signal, sys
        import numpy as np
        from dpl_data.episode_writer import EpisodeWriter
        writer = EpisodeWriter(sys.argv[1], {"task": "towel", "rate_hz": 10.0}, block_frames=4)
        for i in range(8):
            writer.append({"obs/joints": np.float32([i, 1])}, time=0.1 * i)
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    killed = tmp_path / "episode_000003.h5"
    sp.run([sys.executable, "-c", writer_code, str(killed)])
    damaged_metadata(tmp_path / ".episode_000003.h5.partial", partial)
    started = time.perf_counter()
    code, err = run_cli(capsys, ["repair", synthetic_dataset.root])
    assert code == 0, err
    assert time.perf_counter() - started < 10.0
    assert not partial.exists() and len(Dataset(synthetic_dataset.root).episodes) == 3


def test_a_joint_schema_without_its_fields_is_refused(tmp_path, capsys, synthetic_dataset):
    """A schema that is called foxglove.JointStates but defines other fields (here a renamed `position`)."""
    code, err = run_cli(capsys, ["convert", synthetic_dataset.root, "--to", "mcap", "--out", tmp_path / "mcap"])
    assert code == 0, err
    good = sorted((tmp_path / "mcap").glob("*.mcap"))[0]
    bad = rewrite_mcap(good, tmp_path / "bad.mcap", schema=lambda name, data: data.replace(b"position", b"posiIion"))
    assert_refused_in(tmp_path, capsys, ["convert", bad, "--to", "hdf5", "--out", tmp_path / "back"],
                      match="not a JointStates message")
