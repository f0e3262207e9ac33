"""Hostile files (issue 23, item 3): every reader refuses them with one line naming the file and
what is wrong - no traceback, no other exception, no unbounded allocation.

Each case makes its file in a temporary folder (nothing big: a "10-hour" WAV is a sparse file,
a 30000 x 30000 image a header) and calls the reader function the command-line tools call; the
tools turn these errors into ``<prog>: error: <message>`` (checked for a few cases through the
real commands at the end). ``python tests/test_hostile_files.py`` prints the table of cases.
"""

from __future__ import annotations

import io
import os
import pickle
import resource
import struct
import subprocess
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import pytest
import soundfile
import torch
from PIL import Image

from avgen_ros2cli.api import bags
from avgen_sim.errors import AvgenError

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "src" / "avgen_policy" / "avgen_policy" / "models"
MARKER = "hostile-pickle-ran"  # the file a pickle with code in it would create
MEMORY_BOUND_MB = 1500  # no case may raise the test process's peak memory by more than this


@dataclass(frozen=True)
class Case:
    """A hostile file: ``make(folder)`` writes it and returns what the reader is given; ``read``
    is the reader; ``reason`` a phrase its error must contain; ``names`` the file name it must name."""

    name: str
    make: Callable[[Path], Path]
    read: Callable[[Path], object]
    reason: str
    names: str = ""


# -- maps ------------------------------------------------------------------------------------------
GOOD_MAP = {"image": "map.pgm", "resolution": 0.05, "origin": [0.0, 0.0, 0.0], "negate": 0}
GOOD_MAP |= {"occupied_thresh": 0.65, "free_thresh": 0.25}


def _map(folder: Path, drop: str = "", text: str | None = None, **override) -> Path:
    """A map YAML (good but for ``drop`` / ``override`` / a raw ``text``) beside a good 8 x 8 PGM."""
    import yaml

    doc = {k: v for k, v in (GOOD_MAP | override).items() if k != drop}
    path = folder / "map.yaml"
    path.write_text(yaml.safe_dump(doc) if text is None else text)
    if not (folder / "map.pgm").exists():
        Image.fromarray(np.full((8, 8), 254, dtype=np.uint8)).save(folder / "map.pgm")
    return path


def _png() -> bytes:
    buf = io.BytesIO()
    Image.fromarray(np.full((40, 40), 254, dtype=np.uint8)).save(buf, "PNG")
    return buf.getvalue()


def _png_header(width: int, height: int) -> bytes:
    """A PNG of ``width`` x ``height`` (8-bit gray) whose pixel data is empty: a header, in effect."""
    import zlib

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    chunk = b"IHDR" + ihdr
    idat = b"IDAT" + zlib.compress(b"")
    return (
        b"\x89PNG\r\n\x1a\n"
        + struct.pack(">I", len(ihdr))
        + chunk
        + struct.pack(">I", zlib.crc32(chunk))
        + struct.pack(">I", len(idat) - 4)
        + idat
        + struct.pack(">I", zlib.crc32(idat))
    )


def read_map(path: Path) -> object:
    from avgen_sim.mapserver import scene_from_map

    return scene_from_map(path)


def read_scene(path: Path) -> object:
    from avgen_sim.world import SceneLibrary

    return SceneLibrary().get(str(path))


def _scene_json(folder: Path, **override) -> Path:
    import json

    from avgen_sim.scene import Scene

    scene = Scene("s", (0.0, 0.0, 4.0, 4.0), 2.5, np.array([[1.0, 1.0, 2.0, 2.0, 0.0, 1.0]]), np.zeros(1), ["box"])
    data = scene.to_dict() | override
    path = folder / "scene.json"
    path.write_text(json.dumps(data))
    return path


MAP_CASES = [
    Case("map: missing image key", lambda d: _map(d, drop="image"), read_map, "missing required key 'image'"),
    Case("map: missing resolution", lambda d: _map(d, drop="resolution"), read_map, "'resolution'"),
    Case("map: missing origin", lambda d: _map(d, drop="origin"), read_map, "'origin'"),
    Case("map: missing occupied_thresh", lambda d: _map(d, drop="occupied_thresh"), read_map, "'occupied_thresh'"),
    Case("map: resolution 0", lambda d: _map(d, resolution=0.0), read_map, "resolution"),
    Case("map: resolution negative", lambda d: _map(d, resolution=-0.05), read_map, "resolution"),
    Case("map: resolution NaN", lambda d: _map(d, resolution=float("nan")), read_map, "resolution"),
    Case("map: resolution infinite", lambda d: _map(d, resolution=float("inf")), read_map, "resolution"),
    Case("map: resolution 1e9 m", lambda d: _map(d, resolution=1e9), read_map, "resolution"),
    Case("map: resolution 1e-12 m", lambda d: _map(d, resolution=1e-12), read_map, "resolution"),
    Case("map: origin NaN", lambda d: _map(d, origin=[float("nan"), 0.0, 0.0]), read_map, "origin"),
    Case("map: origin of 2 numbers", lambda d: _map(d, origin=[0.0, 0.0]), read_map, "origin"),
    Case("map: thresholds swapped", lambda d: _map(d, occupied_thresh=0.2, free_thresh=0.7), read_map, "thresh"),
    Case("map: not YAML", lambda d: _map(d, text="image: [unclosed\n\x00\x01"), read_map, "YAML"),
    Case("map: a YAML list", lambda d: _map(d, text="- 1\n- 2\n"), read_map, "mapping"),
    Case("map: image missing", lambda d: _map(d, image="nowhere.pgm"), read_map, "not found", "nowhere.pgm"),
    Case("map: image is a folder", lambda d: _mkdir(d / "sub") and _map(d, image="sub"), read_map, "not a file", "sub"),
    Case("map: image is the YAML itself", lambda d: _map(d, image="map.yaml"), read_map, "cannot read map image"),
    Case(
        "map: image points to /etc/passwd",
        lambda d: _map(d, image="/etc/passwd"),
        read_map,
        "cannot read map image",
        "passwd",
    ),
    Case("map: image of 0 bytes", lambda d: _img(d, b""), read_map, "cannot read map image", "map.pgm"),
    Case(
        "map: PGM 30000 x 30000 header",
        lambda d: _img(d, b"P5\n30000 30000\n255\n" + bytes(16)),
        read_map,
        "large",
        "map.pgm",
    ),
    Case(
        "map: PGM 6000 x 6000 header",
        lambda d: _img(d, b"P5\n6000 6000\n255\n" + bytes(16)),
        read_map,
        "6000 x 6000",
        "map.pgm",
    ),
    Case(
        "map: PGM truncated",
        lambda d: _img(d, b"P5\n100 100\n255\n" + bytes(50)),
        read_map,
        "cannot read map image",
        "map.pgm",
    ),
    Case(
        "map: PGM negative width",
        lambda d: _img(d, b"P5\n-5 5\n255\n" + bytes(25)),
        read_map,
        "cannot read map image",
        "map.pgm",
    ),
    Case("map: PGM 0 x 0", lambda d: _img(d, b"P5\n0 0\n255\n"), read_map, "cannot read map image", "map.pgm"),
    Case(
        "map: PGM max value 0",
        lambda d: _img(d, b"P5\n4 4\n0\n" + bytes(16)),
        read_map,
        "cannot read map image",
        "map.pgm",
    ),
    Case(
        "map: text named .pgm",
        lambda d: _img(d, b"hello, not an image\n" * 10),
        read_map,
        "cannot read map image",
        "map.pgm",
    ),
    Case("map: PNG truncated", lambda d: _img(d, _png()[:60], "map.png"), read_map, "cannot read map image", "map.png"),
    Case(
        "map: PNG 30000 x 30000 header",
        lambda d: _img(d, _png_header(30000, 30000), "map.png"),
        read_map,
        "large",
        "map.png",
    ),
    Case(
        "map: PNG of garbage",
        lambda d: _img(d, b"\x89PNG\r\n\x1a\n" + os.urandom(200), "map.png"),
        read_map,
        "cannot read map image",
        "map.png",
    ),
    Case("scene: negative box size", lambda d: _scene_json(d, boxes=[[2, 2, 1, 1, 0, 1]]), read_scene, "negative size"),
    Case("scene: not JSON", lambda d: _txt(d / "scene.json", "{'no': json"), read_scene, "not valid JSON"),
    Case("scene: not a scene", lambda d: _txt(d / "scene.json", '{"a": 1}'), read_scene, "not an avgen-scene file"),
]


def _img(folder: Path, data: bytes, name: str = "map.pgm") -> Path:
    """A map YAML whose image is ``data``."""
    path = _map(folder, image=name)
    (folder / name).write_bytes(data)
    return path


def _txt(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


# -- sounds ----------------------------------------------------------------------------------------
def _wav_header(frames: int, rate: int = 16000, channels: int = 1, bits: int = 16) -> bytes:
    size = frames * channels * bits // 8
    fmt = struct.pack("<HHIIHH", 1, channels, rate, rate * channels * bits // 8, channels * bits // 8, bits)
    riff = min(36 + size, 0xFFFFFFFF)
    return (
        b"RIFF"
        + struct.pack("<I", riff)
        + b"WAVEfmt "
        + struct.pack("<I", 16)
        + fmt
        + b"data"
        + struct.pack("<I", size)
    )


def _sparse_wav(folder: Path, seconds: float, rate: int = 16000, channels: int = 1) -> Path:
    """A WAV of ``seconds`` of (zero) samples that takes no disk: the data is a hole in the file."""
    frames = int(seconds * rate)
    path = folder / "long.wav"
    with path.open("wb") as f:
        f.write(_wav_header(frames, rate, channels))
        f.truncate(44 + frames * channels * 2)
    return path


def _float_wav(folder: Path, data: np.ndarray, name: str = "s.wav") -> Path:
    path = folder / name
    soundfile.write(path, data, 16000, subtype="FLOAT")
    return path


def _noise(seconds: float = 1.0) -> np.ndarray:
    return 0.1 * np.random.default_rng(0).standard_normal(int(16000 * seconds))


def read_sound(path: Path) -> object:
    from avgen_sim.sounds import read_audio

    return read_audio(path)


def read_sound_folder(path: Path) -> object:
    from avgen_sim.sounds import load_sound_folder

    return load_sound_folder(path)


def _flac_truncated(folder: Path) -> Path:
    path = folder / "cut.flac"
    soundfile.write(path, _noise(2.0), 16000)
    path.write_bytes(path.read_bytes()[:300])
    return path


def _nan_with_signal(folder: Path) -> Path:
    x = _noise()
    x[100:200] = np.nan
    return _float_wav(folder, x)


def _folder_of_hostile(folder: Path) -> Path:
    sounds = folder / "sounds"
    sounds.mkdir()
    (sounds / "empty.wav").write_bytes(b"")
    _float_wav(sounds, np.zeros(16000), "silent.wav")
    (sounds / "notes.ogg").write_text("not audio")
    return sounds


SOUND_CASES = [
    Case("sound: 0-byte file", lambda d: _txt(d / "e.wav", ""), read_sound, "cannot read audio", "e.wav"),
    Case("sound: WAV with no frames", lambda d: _bytes(d / "n.wav", _wav_header(0)), read_sound, "empty", "n.wav"),
    Case("sound: silent", lambda d: _float_wav(d, np.zeros(16000)), read_sound, "silent"),
    Case("sound: DC only (silent)", lambda d: _float_wav(d, np.full(16000, 0.5)), read_sound, "silent"),
    Case("sound: NaN-filled", lambda d: _float_wav(d, np.full(16000, np.nan)), read_sound, "NaN"),
    Case("sound: NaN in a signal", _nan_with_signal, read_sound, "NaN"),
    Case("sound: Inf samples", lambda d: _float_wav(d, np.where(_noise() > 0, np.inf, 0.1)), read_sound, "Inf"),
    Case("sound: 10 hours long", lambda d: _sparse_wav(d, 36000), read_sound, "long", "long.wav"),
    Case("sound: 10 h at 48 kHz", lambda d: _sparse_wav(d, 36000, 48000), read_sound, "long", "long.wav"),
    Case("sound: not audio", lambda d: _txt(d / "t.wav", "just some text\n" * 100), read_sound, "cannot read audio"),
    Case("sound: random bytes", lambda d: _bytes(d / "r.flac", os.urandom(4096)), read_sound, "cannot read audio"),
    Case("sound: FLAC truncated", _flac_truncated, read_sound, "cut.flac"),
    Case(
        "sound: sample rate 1 Hz",
        lambda d: _bytes(d / "r.wav", _wav_header(64, rate=1) + bytes(128)),
        read_sound,
        "rate",
    ),
    Case("sound: folder of hostile files", _folder_of_hostile, read_sound_folder, "no usable", "sounds"),
]


def _bytes(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


# -- SOFA ------------------------------------------------------------------------------------------
def _sofa(folder: Path, convention: str | None = "SimpleFreeFieldHRIR", ir=None, rate=16000.0, pos=None, **kw) -> Path:
    path = folder / "head.sofa"
    if ir is None:
        ir = np.zeros((2, 2, 64))
        ir[0, 0, 10], ir[1, 1, 10] = 1.0, 1.0
    with h5py.File(path, "w") as f:
        f.attrs["Conventions"] = "SOFA"
        if convention is not None:
            f.attrs["SOFAConventions"] = convention
        if kw.get("huge"):
            f.create_dataset("Data.IR", shape=(200_000, 2, 4096), dtype="f8", chunks=(1, 2, 4096))
        elif ir is not False:
            f["Data.IR"] = ir
        if rate is not None:
            f["Data.SamplingRate"] = np.array([rate])
        p = f.create_dataset("SourcePosition", data=np.array([[90.0, 0, 1], [-90.0, 0, 1]]) if pos is None else pos)
        p.attrs["Type"] = "spherical"
    return path


def read_sofa(path: Path) -> object:
    from avgen_sim.hrtf import SofaHRTF

    return SofaHRTF(path, 16000)


def _sofa_truncated(folder: Path) -> Path:
    path = _sofa(folder)
    path.write_bytes(path.read_bytes()[:1000])
    return path


SOFA_CASES = [
    Case("sofa: convention GeneralFIR", lambda d: _sofa(d, "GeneralFIR"), read_sofa, "convention 'GeneralFIR'"),
    Case("sofa: convention SingleRoomDRIR", lambda d: _sofa(d, "SingleRoomDRIR"), read_sofa, "not supported"),
    Case("sofa: no convention", lambda d: _sofa(d, None), read_sofa, "convention"),
    Case("sofa: not HDF5", lambda d: _txt(d / "head.sofa", "not hdf5"), read_sofa, "cannot read SOFA file"),
    Case("sofa: truncated", _sofa_truncated, read_sofa, "head.sofa"),
    Case("sofa: no Data.IR", lambda d: _sofa(d, ir=False), read_sofa, "Data.IR"),
    Case("sofa: no sampling rate", lambda d: _sofa(d, rate=None), read_sofa, "Data.SamplingRate"),
    Case("sofa: 3 receivers", lambda d: _sofa(d, ir=np.zeros((2, 3, 64))), read_sofa, "receivers"),
    Case("sofa: NaN impulse responses", lambda d: _sofa(d, ir=np.full((2, 2, 64), np.nan)), read_sofa, "NaN"),
    Case("sofa: silent impulse responses", lambda d: _sofa(d, ir=np.zeros((2, 2, 64))), read_sofa, "silent"),
    Case("sofa: sampling rate 0", lambda d: _sofa(d, rate=0.0), read_sofa, "sampling rate"),
    Case("sofa: 3 positions for 2 IRs", lambda d: _sofa(d, pos=np.zeros((3, 3)) + 1), read_sofa, "SourcePosition"),
    Case("sofa: 0 samples per IR", lambda d: _sofa(d, ir=np.zeros((2, 2, 0))), read_sofa, "Data.IR"),
    Case("sofa: 13 GB of IRs declared", lambda d: _sofa(d, huge=True), read_sofa, "Data.IR"),
]


# -- bags ------------------------------------------------------------------------------------------
STRING = "std_msgs/msg/String"


def _chatter(folder: Path, n: int = 30, close: bool = True, name: str = "bag") -> Path:
    """A bag of std_msgs/String; ``close=False`` leaves it as a killed recorder does (flushed)."""
    writer = bags.BagWriter(folder / name)
    definition = bags.message_definition(STRING)
    topic = bags.Topic("/chatter", STRING, definition=definition, type_hash=bags.type_hash(STRING, definition))
    handle = writer.add_topic(topic)
    for i in range(n):
        text = f"hello {i}".encode()
        writer.write(handle, 1_000_000_000 + i, b"\x00\x01\x00\x00" + struct.pack("<I", len(text) + 1) + text + b"\0")
        if i % 10 == 9:
            writer.flush()
    if close:
        writer.close()
    return folder / name


def _mcap_of(bag: Path) -> Path:
    return next(bag.glob("*.mcap"))


def _rewrite(bag: Path, edit: Callable[[bytes], bytes]) -> Path:
    f = _mcap_of(bag)
    f.write_bytes(edit(f.read_bytes()))
    return bag


def _huge_length(data: bytes) -> bytes:
    """The first record after the magic claims 1 TiB."""
    return data[:9] + struct.pack("<Q", 1 << 40) + data[17:]


def _hole(data: bytes) -> bytes:
    """The middle third zeroed, as a lost block of a crashed file system leaves it."""
    n = len(data)
    return data[: n // 3] + bytes(n // 3) + data[2 * (n // 3) :]


def _metadata(bag: Path, edit: Callable[[str], str]) -> Path:
    meta = bag / "metadata.yaml"
    meta.write_text(edit(meta.read_text()))
    return bag


def read_bag(path: Path) -> object:
    """What ``ros2 bag info`` and ``play`` do: open it and read every message."""
    with bags.Bag(path) as bag:
        list(bag.messages())
        if bag.info.warnings:  # read up to a damage: refused as complete, the warning says why
            raise bags.BagError(" ".join(bag.info.warnings))
    return None


def read_replay(path: Path) -> object:
    from avgen_bringup.replay import read_bag as replay_read

    topics = {"audio": "/avgen/audio", "depth": "/camera/depth/image_raw", "odom": "/odom", "episode": "/avgen/episode"}
    return replay_read(path, topics)


BAG_CASES = [
    Case("bag: missing", lambda d: d / "nope", read_bag, "does not exist", "nope"),
    Case("bag: empty folder", lambda d: _mkdir(d / "empty"), read_bag, "not a rosbag2 bag", "empty"),
    Case("bag: MCAP of 3 bytes", lambda d: _rewrite(_chatter(d), lambda b: b[:3]), read_bag, "not an MCAP file"),
    Case(
        "bag: bad magic", lambda d: _rewrite(_chatter(d), lambda b: b"GIF89a\0\0" + b[8:]), read_bag, "not an MCAP file"
    ),
    Case(
        "bag: MCAP truncated in the data",
        lambda d: _rewrite(_chatter(d), lambda b: b[: len(b) // 2]),
        read_bag,
        "was not closed",
    ),
    Case(
        "bag: unclosed MCAP cut mid-record",
        lambda d: _rewrite(_chatter(d, close=False), lambda b: b[:-7]),
        read_bag,
        "ends inside a record",
    ),
    Case("bag: record claims 1 TiB", lambda d: _rewrite(_chatter(d, close=False), _huge_length), read_bag, "bag.mcap"),
    Case("bag: a hole in the MCAP", lambda d: _rewrite(_chatter(d, close=False), _hole), read_bag, "bag.mcap"),
    Case(
        "bag: metadata.yaml truncated", lambda d: _metadata(_chatter(d), lambda t: t[:200]), read_bag, "metadata.yaml"
    ),
    Case(
        "bag: metadata without message_count",
        lambda d: _metadata(_chatter(d), _drop_key("message_count")),
        read_bag,
        "lacks",
    ),
    Case(
        "bag: metadata lists a missing file",
        lambda d: _metadata(_chatter(d), lambda t: t.replace("bag.mcap", "gone.mcap")),
        read_bag,
        "missing",
    ),
    Case("replay: no sensor topics", lambda d: _chatter(d), read_replay, "has no /avgen/audio"),
    Case(
        "replay: /odom of the wrong type",
        lambda d: _typed_bag(d, STRING),
        read_replay,
        "expected nav_msgs/msg/Odometry",
    ),
    Case(
        "replay: bytes that are not their type",
        lambda d: _typed_bag(d, "nav_msgs/msg/Odometry"),
        read_replay,
        "cannot be decoded",
    ),
    # replay reads an unclosed bag up to its last complete chunk (a killed recorder's); this one
    # then has none of the stack's topics
    Case(
        "replay: truncated MCAP",
        lambda d: _rewrite(_chatter(d), lambda b: b[: len(b) // 2]),
        read_replay,
        "has no /avgen/audio",
    ),
]


def _mkdir(path: Path) -> Path:
    path.mkdir()
    return path


def _drop_key(key: str) -> Callable[[str], str]:
    return lambda text: "\n".join(line for line in text.splitlines() if not line.startswith(f"  {key}:"))


def _typed_bag(folder: Path, odom_type: str) -> Path:
    """A bag with /avgen/audio, /camera/depth/image_raw and /odom of ``odom_type`` holding bytes
    that are not messages of it (a few garbage bytes)."""
    writer = bags.BagWriter(folder / "bag")
    handles = []
    for name, typ in (
        ("/avgen/audio", "avgen_msgs/msg/BinauralAudio"),
        ("/camera/depth/image_raw", "sensor_msgs/msg/Image"),
        ("/odom", odom_type),
    ):
        definition = bags.message_definition(typ)
        handles.append(
            writer.add_topic(bags.Topic(name, typ, definition=definition, type_hash=bags.type_hash(typ, definition)))
        )
    for i, h in enumerate(handles):
        writer.write(h, 1_000_000_000 + i, b"\x00\x01\x00\x00\x07")
    writer.close()
    return folder / "bag"


# -- checkpoints -----------------------------------------------------------------------------------
class _RunsCode:
    """A pickle whose loading runs code: it would create the marker file."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def read_checkpoint(path: Path) -> object:
    from avgen_policy.checkpoint import load_policy

    return load_policy(str(path))


def read_av_wan(path: Path) -> object:
    from avgen_policy.checkpoint import load

    return load(str(path), expect_agent="av_wan")


def _shipped(folder: Path, edit: Callable[[dict], dict] | None = None, name: str = "ck.pt") -> Path:
    data = torch.load(SHIPPED / "av_nav.pt", map_location="cpu", weights_only=True)
    path = folder / name
    torch.save(edit(data) if edit else data, path)
    return path


def _cut(folder: Path) -> Path:
    path = folder / "ck.pt"
    path.write_bytes((SHIPPED / "av_nav.pt").read_bytes()[:100_000])
    return path


def _flip_tensor_bytes(folder: Path) -> Path:
    """Bytes of a stored tensor changed in place (the zip's CRC no longer matches)."""
    path = _shipped(folder)
    raw = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as z:
        info = max(z.infolist(), key=lambda i: i.file_size)
    start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra) + 64
    raw[start : start + 64] = bytes(64)
    path.write_bytes(bytes(raw))
    return path


def _code_pickle(folder: Path, as_torch: bool) -> Path:
    path = folder / "ck.pt"
    evil = {"format": "avgen-checkpoint", "version": 1, "config": _RunsCode(folder / MARKER)}
    if as_torch:
        torch.save(evil, path)
    else:
        path.write_bytes(pickle.dumps(evil, protocol=2))
    return path


def _drop(key: str) -> Callable[[dict], dict]:
    return lambda d: {k: v for k, v in d.items() if k != key}


def _reshape_first(d: dict) -> dict:
    model = dict(d["model"])
    first = next(iter(model))
    model[first] = torch.zeros(3, 3)
    return d | {"model": model}


CHECKPOINT_CASES = [
    Case("checkpoint: missing", lambda d: d / "none.pt", read_checkpoint, "not found", "none.pt"),
    Case("checkpoint: 0 bytes", lambda d: _bytes(d / "ck.pt", b""), read_checkpoint, "not a readable checkpoint"),
    Case("checkpoint: truncated", _cut, read_checkpoint, "not a readable checkpoint"),
    Case("checkpoint: tensor bytes tampered", _flip_tensor_bytes, read_checkpoint, "ck.pt"),
    Case(
        "checkpoint: not ours",
        lambda d: _torch(d, {"weights": torch.zeros(2)}),
        read_checkpoint,
        "not an avgen-checkpoint",
    ),
    Case("checkpoint: version 99", lambda d: _shipped(d, lambda x: x | {"version": 99}), read_checkpoint, "version 99"),
    Case(
        "checkpoint: config tampered",
        lambda d: _shipped(d, lambda x: x | {"config": {"agent": 7}}),
        read_checkpoint,
        "config",
    ),
    Case("checkpoint: no model", lambda d: _shipped(d, _drop("model")), read_checkpoint, "model"),
    Case(
        "checkpoint: model not a dict", lambda d: _shipped(d, lambda x: x | {"model": [1, 2]}), read_checkpoint, "model"
    ),
    Case("checkpoint: a weight reshaped", lambda d: _shipped(d, _reshape_first), read_checkpoint, "weights do not fit"),
    Case("checkpoint: another agent", lambda d: _shipped(d), read_av_wan, "av_nav checkpoint, but an av_wan"),
    Case("checkpoint: torch pickle with code", lambda d: _code_pickle(d, True), read_checkpoint, "ck.pt"),
    Case("checkpoint: raw pickle with code", lambda d: _code_pickle(d, False), read_checkpoint, "ck.pt"),
    Case("checkpoint: a folder", lambda d: _mkdir(d / "ck.pt"), read_checkpoint, "ck.pt"),
]


def _torch(folder: Path, obj: object) -> Path:
    path = folder / "ck.pt"
    torch.save(obj, path)
    return path


CASES = MAP_CASES + SOUND_CASES + SOFA_CASES + BAG_CASES + CHECKPOINT_CASES


# -- running the cases -----------------------------------------------------------------------------
def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def refusal(case: Case, folder: Path) -> tuple[bool, str]:
    """(refused cleanly, what happened): an AvgenError or BagError, one line, naming the file and
    the reason, without running a pickle's code or a jump in peak memory."""
    folder.mkdir(parents=True, exist_ok=True)
    path = case.make(folder)
    before = _peak_mb()
    try:
        case.read(path)
    except (AvgenError, bags.BagError) as exc:
        message = str(exc)
    except Exception as exc:  # what a reader must never do: the result of the case
        return False, f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"[:160]
    else:
        return False, "accepted"
    grew = _peak_mb() - before
    named = case.names or path.name
    problems = []
    if "\n" in message:
        problems.append("more than one line")
    if named not in message:
        problems.append(f"does not name {named}")
    if case.reason.lower() not in message.lower():
        problems.append(f"does not say '{case.reason}'")
    if (folder / MARKER).exists():
        problems.append("the pickle's code ran")
    if grew > MEMORY_BOUND_MB:
        problems.append(f"peak memory grew {grew:.0f} MB")
    return not problems, (message if not problems else f"{'; '.join(problems)}: {message}")[:200]


RESULTS: dict[str, bool] = {}


def test_there_are_at_least_40_cases() -> None:
    assert len(CASES) >= 40 and len({c.name for c in CASES}) == len(CASES)


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_a_hostile_file_is_refused_cleanly(case: Case, tmp_path: Path) -> None:
    ok, what = refusal(case, tmp_path)
    RESULTS[case.name] = ok
    assert ok, what


def test_summary_line(request: pytest.FixtureRequest, tmp_path: Path) -> None:
    """The acceptance line, on the terminal with or without ``-s``; cases that a ``-k`` selection
    or another pytest-xdist worker left out are run here."""
    for i, case in enumerate(CASES):
        if case.name not in RESULTS:
            RESULTS[case.name] = refusal(case, tmp_path / f"c{i}")[0]
    refused = sum(RESULTS[c.name] for c in CASES)
    line = f"hostile files: {len(CASES)} refused cleanly: {refused}"
    print(line)
    request.node.user_properties.append(("fault summary", line))  # the suite's closing lines, from any worker
    reporter = request.config.pluginmanager.get_plugin("terminalreporter")
    capture = request.config.pluginmanager.get_plugin("capturemanager")
    if reporter is not None and capture is not None:  # none on an xdist worker: the line is in the output
        with capture.global_and_fixture_disabled():
            reporter.write_line("")
            reporter.write_line(line)
    assert refused == len(CASES), line


# -- the commands users run ------------------------------------------------------------------------
def _command(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(ROOT / "tools" / "bin" / "ros2"), *argv], capture_output=True, text=True, timeout=120)


def _case(name: str) -> Case:
    return next(c for c in CASES if c.name == name)


RIR = ("--scene", "home-v1-00003", "--source", "3", "3", "--listener", "5", "5")
COMMAND_CASES = [  # (tool, case, its command line from (file, folder))
    (
        "show_scene",
        _case("map: resolution 1e9 m"),
        lambda p, d: ("run", "avgen_sim", "show_scene", "--scene", str(p), "--out", str(d / "o.png")),
    ),
    ("sounds", _case("sound: 10 hours long"), lambda p, d: ("run", "avgen_sim", "sounds", "--folder", str(p.parent))),
    (
        "render_rir",
        _case("sofa: convention GeneralFIR"),
        lambda p, d: ("run", "avgen_sim", "render_rir", *RIR, "--sofa", str(p), "--out", str(d / "r.wav")),
    ),
    ("bag info", _case("bag: bad magic"), lambda p, d: ("bag", "info", str(p))),
    (
        "evaluate",
        _case("checkpoint: torch pickle with code"),
        lambda p, d: ("run", "avgen_policy", "evaluate", "--checkpoint", str(p), "--episodes", "1"),
    ),
]


@pytest.mark.parametrize(("tool", "case", "argv"), COMMAND_CASES, ids=[c[0] for c in COMMAND_CASES])
def test_the_commands_print_one_line(tool: str, case: Case, argv, tmp_path: Path) -> None:
    path = case.make(tmp_path)
    r = _command(*argv(path, tmp_path))
    assert r.returncode != 0, r.stdout
    assert "Traceback" not in r.stderr, r.stderr
    errors = [line for line in r.stderr.splitlines() if "error" in line.lower()]
    assert len(errors) == 1 and (case.names or path.name) in errors[0], r.stderr
    assert not (tmp_path / MARKER).exists()


if __name__ == "__main__":  # the audit table
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        n_ok = 0
        for i, case in enumerate(CASES):
            ok, what = refusal(case, Path(tmp) / f"c{i}")
            n_ok += ok
            print(f"{'ok  ' if ok else 'FAIL'} | {case.name} | {what}")
        print(f"hostile files: {len(CASES)} refused cleanly: {n_ok}")
