"""Mutation fuzzing of the readers and the CLI with damaged and hostile files (docs/benchmark.md,
section "Damaged and hostile input files").

    nice python benchmarks/fuzz_readers.py [--per-format 80] [--seed 1] [--no-fill] [--only FMT]

Seeds (written to WORK/seeds): small real files from the shared data (C3D Intel float and DEC
integer, a CMU BVH and AMC+ASF cut to a few frames), rankfill's own outputs for the formats with no
shared sample (C3D, TRC, CSV, NPZ), and hand-made QTM TSV and Nexus CSV exports. Each is mutated:
truncation at many offsets, random byte flips and chunk deletions/insertions/duplications, and
per-format lies (C3D header words and parameters set to 0 / -1 / huge / NaN, parameter dimensions
and names; BVH Frames, Frame Time, CHANNELS, End Site, nesting; AMC frame numbering, bones and
values; ASF sections; text formats: NaN/inf/odd tokens, ragged rows, deleted/duplicated/swapped
lines, BOM, CRLF, UTF-16, non-UTF-8 bytes, header keys; NPZ arrays of the wrong shape or dtype,
pickles, declared shapes of terabytes), plus empty files and folders named like motion files.

Every case runs three forked children, each under RLIMIT_AS 3 GB and a 20 s wall limit:
``rankfill.read(path)``, ``rankfill info path`` and ``rankfill fill path -o OUT``. Recorded per step
(WORK/results.jsonl): the outcome (a Motion's shape, the rankfill error and its message, another
exception with its traceback, the exit code), wall and CPU seconds, peak RSS, whether the input's
bytes changed and what was left in the output folder. The summary flags tracebacks, exit codes
other than 0 and 2, timeouts, deaths, MemoryErrors, RSS over 800 MB, errors whose message does not
name the file, changed inputs and stray outputs; silent wrong answers (a damaged file read without
an error) are listed as the cases read whose shape differs from the seed's, to be judged by eye.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import os
import random
import re
import resource
import shutil
import signal
import struct
import sys
import time
import traceback
import warnings
import zipfile
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ["COLUMNS"] = "200"  # one error line, whatever the terminal

import numpy as np

import rankfill
from rankfill.cli import app
from rankfill.errors import RankfillError
from rankfill.motion import Motion

Cases = Iterator[tuple[str, bytes]]
WORK = Path("/tmp/rankfill-fuzz")
SEEDS = WORK / "seeds"
CASES = WORK / "cases"
OUT = WORK / "out"
TIMEOUT = 20.0
AS_LIMIT = 3 * 1024**3

TOKENS = [
    "nan",
    "NaN",
    "-nan",
    "inf",
    "-inf",
    "Infinity",
    "1e999",
    "-1e999",
    "",
    "abc",
    "1,5",
    "0x10",
    "99999999999999999999",
    "-1",
    "0",
    "1e-400",
    "\u0661",
    "1_0",
    "+",
    ".",
    "\x00",
    "\t",
    "  ",
    "9" * 400,
    "NULL",
    "-",
]
NUMBER = re.compile(rb"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


# ------------------------------------------------------------------------ generic mutations
def truncations(data: bytes, rng: random.Random, n: int):
    offs = {0, 1, len(data) - 1, len(data) // 2}
    while len(offs) < n:
        offs.add(rng.randrange(0, len(data)))
    for o in sorted(offs):
        yield f"trunc{o}", data[:o]


def flips(data: bytes, rng: random.Random, n: int, lo: int = 0, hi: int | None = None):
    hi = len(data) if hi is None else min(hi, len(data))
    for i in range(n):
        b = bytearray(data)
        k = rng.choice([1, 1, 2, 4, 8, 16])
        for _ in range(k):
            b[rng.randrange(lo, hi)] = rng.randrange(256)
        yield f"flip{i}x{k}", bytes(b)


def chunks(data: bytes, rng: random.Random, n: int):
    for i in range(n):
        b = bytearray(data)
        a = rng.randrange(len(b))
        ln = rng.randrange(1, 200)
        op = rng.choice(["del", "dup", "ins"])
        if op == "del":
            del b[a : a + ln]
        elif op == "dup":
            b[a:a] = b[a : a + ln]
        else:
            b[a:a] = bytes(rng.randrange(256) for _ in range(ln))
        yield f"chunk{i}{op}", bytes(b)


# ------------------------------------------------------------------------ text mutations
def text_mutations(data: bytes, rng: random.Random, n: int):
    lines = data.split(b"\n")
    nums = [m.span() for m in NUMBER.finditer(data)]
    yield "bom", b"\xef\xbb\xbf" + data
    yield "crlf", data.replace(b"\n", b"\r\n")
    yield "cr", data.replace(b"\n", b"\r")
    yield "utf16", data.decode("latin-1").encode("utf-16")
    yield "nul_after_header", data.replace(b"\n", b"\n\x00", 1)
    yield "only_first_line", lines[0] + b"\n"
    yield "no_final_newline", data.rstrip(b"\n")
    yield "latin1_byte", data.replace(b"\n", b"\xe9\xff\n", 3)
    for i in range(n):
        kind = rng.choice(
            ["tok", "tok", "tok", "delline", "dupline", "swap", "ragged", "blank", "nonutf8"]
        )
        if kind == "tok" and nums:
            s, e = nums[rng.randrange(len(nums))]
            t = rng.choice(TOKENS).encode()
            yield f"tok{i}_{t[:8]!r}@{s}", data[:s] + t + data[e:]
        elif kind == "delline":
            j = rng.randrange(len(lines))
            yield f"del{i}L{j + 1}", b"\n".join(lines[:j] + lines[j + 1 :])
        elif kind == "dupline":
            j = rng.randrange(len(lines))
            yield f"dup{i}L{j + 1}", b"\n".join(lines[: j + 1] + lines[j:])
        elif kind == "swap":
            j, k = rng.randrange(len(lines)), rng.randrange(len(lines))
            L = list(lines)
            L[j], L[k] = L[k], L[j]
            yield f"swap{i}L{j + 1}L{k + 1}", b"\n".join(L)
        elif kind == "ragged":
            j = rng.randrange(len(lines))
            L = list(lines)
            sep = b"\t" if b"\t" in L[j] else b"," if b"," in L[j] else b" "
            parts = L[j].split(sep)
            if rng.random() < 0.5 and len(parts) > 1:
                parts = parts[: rng.randrange(1, len(parts))]
            else:
                parts = parts + [b"1.5"] * rng.randrange(1, 5)
            L[j] = sep.join(parts)
            yield f"ragged{i}L{j + 1}", b"\n".join(L)
        elif kind == "blank":
            j = rng.randrange(len(lines))
            yield f"blank{i}L{j + 1}", b"\n".join([*lines[:j], b"", *lines[j:]])
        else:
            j = rng.randrange(len(lines))
            L = list(lines)
            L[j] = L[j] + b"\x80\xfe"
            yield f"nonutf8{i}L{j + 1}", b"\n".join(L)


def sub_key(data: bytes, pattern: bytes, values: list[bytes], tag: str):
    """Replace group 1 of the first match of pattern with each value."""
    m = re.search(pattern, data)
    if not m:
        return
    for v in values:
        yield f"{tag}={v[:10]!r}", data[: m.start(1)] + v + data[m.end(1) :]


HUGE = [
    b"0",
    b"-1",
    b"1000000000",
    b"99999999999999999999999",
    b"nan",
    b"inf",
    b"-5",
    b"2.5",
    b"abc",
    b"",
]


#: Marker names a terminal or rich's markup would act on.
HOSTILE_NAMES = [b"M[/x]", b"[bold red]M[/]", b"E\x1b]0;title\x07\x1b[31m", b"\x9b2J"]


def hostile_names(data: bytes, name: bytes, tag: str) -> Cases:
    """The seed with its marker ``name`` replaced by names that are markup or escapes."""
    for k, new in enumerate(HOSTILE_NAMES):
        yield f"{tag}_name{k}", data.replace(name, new, 1)


def trc_specific(data: bytes):
    yield from hostile_names(data, b"M2", "trc")
    lines = data.split(b"\n")
    vals = lines[2].split(b"\t")
    for idx, tag in [
        (0, "DataRate"),
        (1, "CameraRate"),
        (2, "NumFrames"),
        (3, "NumMarkers"),
        (4, "Units"),
        (6, "OrigStart"),
    ]:
        for v in [*HUGE, b"furlong"]:
            V = list(vals)
            V[idx] = v
            L = list(lines)
            L[2] = b"\t".join(V)
            yield f"trc_{tag}={v[:10]!r}", b"\n".join(L)
    # duplicate frame numbers and out of order
    L = list(lines)
    L[8] = b"1" + L[8][L[8].index(b"\t") :]
    yield "trc_dupframe", b"\n".join(L)
    L = list(lines)
    L[7], L[9] = L[9], L[7]
    yield "trc_swaprows", b"\n".join(L)
    L = list(lines)
    L[3] = L[3].replace(b"M1", b"M0")
    yield "trc_dupname", b"\n".join(L)
    L = list(lines)
    L[3] = L[3].replace(b"M1", b"")
    yield "trc_emptyname", b"\n".join(L)
    yield "trc_header_only", b"\n".join(lines[:6]) + b"\n"
    yield "trc_header5", b"\n".join(lines[:5]) + b"\n"
    for n_ in [1, 2, 3]:
        yield f"trc_first{n_}", b"\n".join(lines[:n_]) + b"\n"
    L = list(lines)
    L[10] = b"\t".join([b"x"] * 3)
    yield "trc_textrow", b"\n".join(L)


def csv_specific(data: bytes):
    yield from hostile_names(data, b"M2", "csv")
    lines = data.split(b"\n")
    yield "csv_header_only", b"\n".join(lines[:2]) + b"\n"
    yield "csv_comment_only", lines[0] + b"\n"
    for v in HUGE:
        yield from sub_key(data, rb"frame_rate=([^\s,;]+)", [v], "csv_rate")
    yield from sub_key(data, rb"units=([^\s,;]+)", [b"furlong", b"", b"nan"], "csv_units")
    L = list(lines)
    L[3] = L[3].replace(b",", b";")
    yield "csv_semicolon_row", b"\n".join(L)
    L = list(lines)
    L[1] = L[1].replace(b"M1", b"M0")
    yield "csv_dupname", b"\n".join(L)
    L = list(lines)
    L[4], L[6] = L[6], L[4]
    yield "csv_swaprows", b"\n".join(L)
    L = list(lines)
    j = 5
    L[j] = L[j - 1]
    yield "csv_dupframe", b"\n".join(L)
    yield "csv_tab_sep", data.replace(b",", b"\t")


def bvh_specific(data: bytes):
    yield from hostile_names(data, b"LeftLeg", "bvh")
    yield from sub_key(data, rb"Frames:\s*(\d+)", [*HUGE, b"1", b"11", b"13", b"1e9"], "bvh_frames")
    yield from sub_key(data, rb"Frame Time:\s*([0-9.eE-]+)", HUGE, "bvh_ftime")
    yield from sub_key(
        data, rb"CHANNELS\s+(\d+)", [b"0", b"2", b"7", b"-1", b"100000000", b"x"], "bvh_chan0"
    )
    m = list(re.finditer(rb"CHANNELS\s+(\d+)", data))
    if len(m) > 3:
        s = m[3]
        for v in [b"0", b"4", b"9999"]:
            yield f"bvh_chan3={v!r}", data[: s.start(1)] + v + data[s.end(1) :]
    yield "bvh_no_endsite", re.sub(rb"End Site\s*\{[^}]*\}", b"", data, count=1)
    yield "bvh_all_no_endsite", re.sub(rb"End Site\s*\{[^}]*\}", b"", data)
    yield "bvh_missing_brace", data.replace(b"}", b"", 1)
    yield "bvh_extra_brace", data.replace(b"MOTION", b"}\nMOTION", 1)
    yield "bvh_no_motion", data.split(b"MOTION")[0]
    yield (
        "bvh_motion_only_header",
        data.split(b"MOTION")[0] + b"MOTION\nFrames: 0\nFrame Time: 0.01\n",
    )
    yield "bvh_dup_joint", data.replace(b"JOINT lfemur", b"JOINT lhipjoint", 1)
    yield "bvh_bad_channel", data.replace(b"Xrotation", b"Wrotation", 1)
    yield "bvh_offset_nan", re.sub(rb"OFFSET [^\n]*", b"OFFSET nan 0 0", data, count=2)
    yield "bvh_offset_short", re.sub(rb"OFFSET [^\n]*", b"OFFSET 1 2", data, count=2)
    yield (
        "bvh_root_twice",
        data.replace(b"MOTION", data.split(b"MOTION")[0].split(b"HIERARCHY", 1)[1] + b"MOTION", 1),
    )
    # deep nesting
    depth = 5000
    deep = [
        b"HIERARCHY",
        b"ROOT r",
        b"{",
        b"OFFSET 0 0 0",
        b"CHANNELS 3 Xposition Yposition Zposition",
    ]
    for i in range(depth):
        deep += [b"JOINT j%d" % i, b"{", b"OFFSET 0 1 0", b"CHANNELS 1 Zrotation"]
    deep += [b"End Site", b"{", b"OFFSET 0 1 0", b"}"] + [b"}"] * (depth + 1)
    deep += [b"MOTION", b"Frames: 2", b"Frame Time: 0.01"] + [b" ".join([b"0"] * (3 + depth))] * 2
    yield "bvh_deep5000", b"\n".join(deep) + b"\n"
    wide = [
        b"HIERARCHY",
        b"ROOT r",
        b"{",
        b"OFFSET 0 0 0",
        b"CHANNELS 3 Xposition Yposition Zposition",
    ]
    for i in range(20000):
        wide += [b"JOINT j%d" % i, b"{", b"OFFSET 0 1 0", b"}"]
    wide += [b"}", b"MOTION", b"Frames: 3", b"Frame Time: 0.01"] + [b"0 0 0"] * 3
    yield "bvh_wide20000", b"\n".join(wide) + b"\n"


def amc_specific(data: bytes, asf: bytes):
    lines = data.split(b"\n")
    idx = [i for i, ln in enumerate(lines) if ln.strip().isdigit()]

    def with_line(i: int, line: bytes) -> bytes:
        return b"\n".join([*lines[:i], line, *lines[i + 1 :]])

    for name, frame in [
        ("amc_dupframe", b"2"),
        ("amc_outoforder", b"7"),
        ("amc_hugeframe", b"1000000000"),
        ("amc_negframe", b"-3"),
        ("amc_zeroframe", b"0"),
    ]:
        yield name, with_line(idx[2], frame)
    L = list(lines)
    del L[idx[1] + 3]
    yield "amc_missingbone", b"\n".join(L)
    bone = lines[idx[1] + 3]
    yield "amc_nonnumeric", with_line(idx[1] + 3, bone.split(b" ")[0] + b" abc 1 2")
    yield "amc_extravalue", with_line(idx[1] + 3, bone + b" 5")
    yield "amc_fewervalue", with_line(idx[1] + 3, bone.rsplit(b" ", 1)[0])
    yield "amc_unknownbone", with_line(idx[1] + 2, b"nosuchbone 1 2 3")
    L = list(lines)
    L.insert(idx[1] + 2, L[idx[1] + 2])
    yield "amc_dupbone", b"\n".join(L)
    for name, root in [
        ("amc_nanroot", b"root nan 0 0 0 0 0"),
        ("amc_infroot", b"root inf 0 0 0 0 0"),
        ("amc_bigroot", b"root 1e308 1e308 0 0 0 0"),
    ]:
        yield name, with_line(idx[1] + 1, root)
    yield "amc_header_only", b"\n".join(lines[: idx[0]]) + b"\n"
    yield "amc_frame_no_bones", b"\n".join(lines[: idx[0] + 1]) + b"\n"
    yield "amc_asf_missing", None  # handled in runner: ASF removed
    # ASF mutations (AMC intact)
    for name, newasf in [
        ("asf_empty", b""),
        ("asf_trunc_half", asf[: len(asf) // 2]),
        ("asf_no_hierarchy", asf.split(b":hierarchy")[0]),
        ("asf_cycle", asf.replace(b"lhipjoint lfemur", b"lhipjoint lfemur\n  lfemur lhipjoint")),
        ("asf_length_nan", re.sub(rb"length [^\n]*", b"length nan", asf, count=1)),
        ("asf_length_neg", re.sub(rb"length [^\n]*", b"length -5", asf, count=1)),
        ("asf_dir_zero", re.sub(rb"direction [^\n]*", b"direction 0 0 0", asf, count=1)),
        ("asf_dof_bad", asf.replace(b"dof rx ry rz", b"dof rq ry rz", 1)),
        ("asf_mass_huge", asf.replace(b":units", b":units\n  mass 1e999")),
        ("asf_length_unit0", re.sub(rb"length [^\n]*", b"length 0", asf, count=1)),
        ("asf_angle_rad", asf.replace(b"angle deg", b"angle rad")),
        ("asf_dup_bone", asf.replace(b"name lfemur", b"name lhipjoint", 1)),
        ("asf_bomcrlf", b"\xef\xbb\xbf" + asf.replace(b"\n", b"\r\n")),
    ]:
        yield "ASF:" + name, newasf


def qtm_specific(data: bytes):
    yield from hostile_names(data, b"RANK", "qtm")
    for key in [b"NO_OF_FRAMES", b"NO_OF_MARKERS", b"FREQUENCY"]:
        yield from sub_key(data, key + rb"\t([^\n]*)", HUGE, "qtm_" + key.decode())
    yield "qtm_no_names", re.sub(rb"MARKER_NAMES[^\n]*\n", b"", data)
    yield "qtm_no_colrow", re.sub(rb"Frame\tTime[^\n]*\n", b"", data)
    yield "qtm_dupname", data.replace(b"MARKER_NAMES\tRKNE\tRANK", b"MARKER_NAMES\tRKNE\tRKNE")
    yield "qtm_header_only", data.split(b"Frame\t")[0]
    yield "qtm_zeros", re.sub(rb"\n1\t[^\n]*", b"\n1\t0\t0\t0\t0\t0\t0\t0", data)


def nexus_specific(data: bytes):
    yield from hostile_names(data, b"Sub:RASI", "nx")
    lines = data.split(b"\n")
    for v in HUGE:
        L = list(lines)
        L[1] = v
        yield f"nx_rate={v!r}", b"\n".join(L)
    L = list(lines)
    L[2] = b",,Sub:LASI,,,Sub:LASI,,,"
    yield "nx_dupname", b"\n".join(L)
    L = list(lines)
    L[2] = b",,,,,,,,"
    yield "nx_nonames", b"\n".join(L)
    L = list(lines)
    L[3] = b"Frame,Sub Frame,X,Y,Z,X,Y"
    yield "nx_short_cols", b"\n".join(L)
    L = list(lines)
    L[6] = L[5]
    yield "nx_dupframe", b"\n".join(L)
    L = list(lines)
    L[5], L[7] = L[7], L[5]
    yield "nx_swap", b"\n".join(L)
    yield "nx_section_only", b"Trajectories\n"
    yield "nx_no_data", b"\n".join(lines[:5]) + b"\n"
    L = list(lines)
    L[4] = b",,furlong,mm,mm,mm,mm,mm"
    yield "nx_units", b"\n".join(L)
    yield "nx_devices_first", b"Devices\n1000\n,,Force\nFrame,Sub Frame,Fx\n,,N\n1,0,1.0\n\n" + data


def npz_specific(data: bytes, rng: random.Random):
    good = dict(np.load(io.BytesIO(data), allow_pickle=False))

    def pack(d):
        b = io.BytesIO()
        np.savez(b, **d)
        return b.getvalue()

    variants = {
        "npz_pos2d": {**good, "positions": good["positions"][..., 0]},
        "npz_pos_str": {**good, "positions": np.array(["a"])},
        "npz_pos_inf": {
            **good,
            "positions": np.where(
                np.arange(good["positions"].size).reshape(good["positions"].shape) == 5,
                np.inf,
                good["positions"],
            ),
        },
        "npz_rate0": {**good, "frame_rate": np.array(0.0)},
        "npz_rate_nan": {**good, "frame_rate": np.array(np.nan)},
        "npz_rate_arr": {**good, "frame_rate": np.array([1.0, 2.0])},
        "npz_units_bad": {**good, "units": np.array("furlong")},
        "npz_names_short": {**good, "point_names": good["point_names"][:2]},
        "npz_names_dup": {**good, "point_names": np.array(["A"] * len(good["point_names"]))},
        "npz_names_int": {**good, "point_names": np.arange(len(good["point_names"]))},
        "npz_filled_shape": {**good, "filled": np.zeros((3, 3), bool)},
        "npz_filled_int": {**good, "filled": np.full(good["positions"].shape[:2], 7)},
        "npz_edges_oob": {**good, "skeleton_edges": np.array([[0, 99]])},
        "npz_edges_neg": {**good, "skeleton_edges": np.array([[0, -1]])},
        "npz_edges_float": {**good, "skeleton_edges": np.array([[0.5, 1.0]])},
        "npz_lengths_bad": {
            **good,
            "skeleton_edges": np.array([[0, 1]]),
            "skeleton_lengths": np.array([1.0, 2.0]),
        },
        "npz_first_huge": {**good, "first_frame": np.array(2**62)},
        "npz_first_float": {**good, "first_frame": np.array(1.5)},
        "npz_start_nan": {**good, "start_time": np.array(np.nan)},
        "npz_version_big": {**good, "format_version": np.array(99)},
        "npz_version_str": {**good, "format_version": np.array("1")},
        "npz_no_positions": {k: v for k, v in good.items() if k != "positions"},
        "npz_zero_frames": {
            **good,
            "positions": np.zeros((0, len(good["point_names"]), 3)),
            "filled": np.zeros((0, len(good["point_names"])), bool),
        },
        "npz_zero_points": {
            **good,
            "positions": np.zeros((5, 0, 3)),
            "point_names": np.array([], dtype="<U1"),
            "filled": np.zeros((5, 0), bool),
        },
        "npz_pos_complex": {**good, "positions": good["positions"].astype(complex)},
        "npz_pos_bool": {**good, "positions": good["positions"] > 0},
        "npz_pos_f16_big": {**good, "positions": (good["positions"] * 1000).astype(np.float32)},
    }
    for k, d in variants.items():
        yield k, pack(d)
    # object array (pickle) and a huge declared shape
    b = io.BytesIO()
    np.savez(b, **{**good, "point_names": np.array(["a", None], dtype=object)})
    yield "npz_pickle", b.getvalue()
    hdr = "{'descr': '<f8', 'fortran_order': False, 'shape': (1000000000, 100, 3), }"
    hdr = hdr + " " * (118 - len(hdr)) + "\n"
    npy = b"\x93NUMPY\x01\x00" + struct.pack("<H", len(hdr)) + hdr.encode() + b"\x00" * 64
    zb = io.BytesIO()
    with zipfile.ZipFile(zb, "w") as z:
        for k, v in good.items():
            if k != "positions":
                z.writestr(
                    k + ".npy",
                    (lambda a: (lambda bb: (np.save(bb, a), bb.getvalue())[1])(io.BytesIO()))(v),
                )
        z.writestr("positions.npy", npy)
    yield "npz_huge_shape", zb.getvalue()
    # zip bomb: positions compressed claim
    zb = io.BytesIO()
    big = np.zeros((200000, 60, 3))
    bb = io.BytesIO()
    np.save(bb, big)
    with zipfile.ZipFile(zb, "w", zipfile.ZIP_DEFLATED) as z:
        for k, v in good.items():
            if k not in ("positions", "filled"):
                bq = io.BytesIO()
                np.save(bq, v)
                z.writestr(k + ".npy", bq.getvalue())
        z.writestr("positions.npy", bb.getvalue())
    yield "npz_bomb288MB", zb.getvalue()


# ------------------------------------------------------------------------ C3D
def c3d_params(data: bytes):
    """(group, name) -> (offset of param record, offset of data, type, dims, dims offset)."""
    pb = data[0]
    start = (pb - 1) * 512
    pos = start + 4
    groups = {}
    out = {}
    while pos + 4 <= len(data):
        nlen = struct.unpack_from("<b", data, pos)[0]
        gid = struct.unpack_from("<b", data, pos + 1)[0]
        if nlen == 0:
            break
        name = data[pos + 2 : pos + 2 + abs(nlen)].decode("ascii", "replace")
        q = pos + 2 + abs(nlen)
        nxt = struct.unpack_from("<H", data, q)[0]
        if gid < 0:
            groups[-gid] = name
        else:
            ptype = struct.unpack_from("<b", data, q + 2)[0]
            nd = data[q + 3]
            dims = tuple(data[q + 4 : q + 4 + nd])
            out[(gid, name)] = dict(
                rec=pos,
                nameoff=pos + 2,
                data=q + 4 + nd,
                type=ptype,
                dims=dims,
                dimoff=q + 4,
                ndoff=q + 3,
            )
        if nxt == 0:
            break
        pos = q + nxt
    return {(groups.get(g, "?"), n): v for (g, n), v in out.items()}


def c3d_specific(data: bytes, rng: random.Random):
    hdr_words = {
        2: "n_points",
        4: "n_analog",
        6: "first",
        8: "last",
        10: "maxgap",
        16: "data_start",
        18: "analog_ratio",
    }
    for off, name in hdr_words.items():
        for v in [0, 1, 0x7FFF, 0xFFFF, 0x8000]:
            b = bytearray(data)
            struct.pack_into("<H", b, off, v)
            yield f"hdr_{name}={v}", bytes(b)
    for v in [0.0, float("nan"), float("inf"), -0.0, 1e-30, 1e30, 5.0]:
        b = bytearray(data)
        struct.pack_into("<f", b, 12, v)
        yield f"hdr_scale={v}", bytes(b)
        b = bytearray(data)
        struct.pack_into("<f", b, 20, v)
        yield f"hdr_rate={v}", bytes(b)
    for v in [0, 1, 2, 200, 255]:
        b = bytearray(data)
        b[0] = v
        yield f"hdr_pblock={v}", bytes(b)
    pstart = (data[0] - 1) * 512
    for v in [0, 1, 255]:
        b = bytearray(data)
        b[pstart + 2] = v
        yield f"nparamblocks={v}", bytes(b)
    for v in [0, 83, 86, 255]:
        b = bytearray(data)
        b[pstart + 3] = v
        yield f"proc={v}", bytes(b)
    try:
        P = c3d_params(data)
    except Exception:
        P = {}
    proc = data[pstart + 3]
    if proc != 84:
        return

    def setval(p, fmt, v):
        b = bytearray(data)
        struct.pack_into(fmt, b, p["data"], v)
        return bytes(b)

    for key in [
        ("POINT", "USED"),
        ("POINT", "FRAMES"),
        ("POINT", "DATA_START"),
        ("ANALOG", "USED"),
        ("TRIAL", "ACTUAL_START_FIELD"),
        ("TRIAL", "ACTUAL_END_FIELD"),
        ("POINT", "LONG_FRAMES"),
    ]:
        p = P.get(key)
        if p is None:
            continue
        if p["type"] == 2:
            for v in [0, -1, 32767, -32768, 1]:
                yield f"{key[0]}:{key[1]}={v}", setval(p, "<h", v)
        elif p["type"] == 4:
            for v in [0.0, -1.0, 1e9, float("nan"), 4.0e9]:
                yield f"{key[0]}:{key[1]}={v}", setval(p, "<f", v)
    for key in [("POINT", "SCALE"), ("POINT", "RATE"), ("ANALOG", "RATE"), ("ANALOG", "GEN_SCALE")]:
        p = P.get(key)
        if p is None or p["type"] != 4:
            continue
        for v in [0.0, -1.0, float("nan"), float("inf"), 1e30, -1e-30]:
            yield f"{key[0]}:{key[1]}={v}", setval(p, "<f", v)
    for key in [("ANALOG", "SCALE"), ("ANALOG", "OFFSET")]:
        p = P.get(key)
        if p is None or not p["dims"]:
            continue
        for v in [float("nan"), 0.0, 1e30]:
            yield (
                f"{key[0]}:{key[1]}[0]={v}",
                setval(p, "<f" if p["type"] == 4 else "<h", v if p["type"] == 4 else 0),
            )
    for key in [
        ("POINT", "LABELS"),
        ("POINT", "UNITS"),
        ("POINT", "DESCRIPTIONS"),
        ("ANALOG", "LABELS"),
    ]:
        p = P.get(key)
        if p is None:
            continue
        for nd_dims in [(255, 255), (0,), (0, 0), (255, 255, 255), (1, 1)]:
            b = bytearray(data)
            if len(nd_dims) == len(p["dims"]):
                b[p["dimoff"] : p["dimoff"] + len(nd_dims)] = bytes(nd_dims)
                yield f"{key[0]}:{key[1]}.dims={nd_dims}", bytes(b)
        b = bytearray(data)
        b[p["data"] : p["data"] + 4] = b"\xff\xfe\x00\x80"
        yield f"{key[0]}:{key[1]}.oddbytes", bytes(b)
        b = bytearray(data)
        b[p["ndoff"]] = 7
        yield f"{key[0]}:{key[1]}.nd7", bytes(b)
    # group/parameter names with odd bytes
    for key, p in list(P.items())[:6]:
        b = bytearray(data)
        b[p["nameoff"]] = 0xFF
        yield f"name_odd_{key[1]}", bytes(b)
    # data start beyond EOF in both header and param
    b = bytearray(data)
    struct.pack_into("<H", b, 16, len(data) // 512 + 10)
    p = P.get(("POINT", "DATA_START"))
    if p:
        struct.pack_into("<h", b, p["data"], len(data) // 512 + 10)
    yield "data_start_past_eof_both", bytes(b)
    # first > last in header and TRIAL
    b = bytearray(data)
    struct.pack_into("<HH", b, 6, 50, 10)
    yield "first_gt_last", bytes(b)


# ------------------------------------------------------------------------ seeds
def write_seeds(shared: Path) -> None:
    """Small valid files, one or more per format, under SEEDS."""
    if SEEDS.exists():
        shutil.rmtree(SEEDS)
    SEEDS.mkdir(parents=True)
    pkg = Path(rankfill.__file__).parent / "data"
    shutil.copy(pkg / "sample02_pc_real.c3d", SEEDS / "sample02.c3d")
    shutil.copy(shared / "c3d/btkdata/c3d.org_sample10_type-2a.c3d", SEEDS / "dec_type2a.c3d")
    shutil.copy(shared / "c3d/btkdata/c3d.org_sample28_dynamic.C3D", SEEDS / "dynamic.c3d")
    t = np.arange(60) / 60.0
    pos = np.stack(
        [
            np.stack(
                [
                    100 * np.sin(2 * np.pi * (t + k / 7)),
                    50 * np.cos(2 * np.pi * t) + k,
                    900 + 10 * k + t,
                ],
                -1,
            )
            for k in range(6)
        ],
        1,
    )
    pos[10:20, 2] = np.nan
    m = Motion(pos, [f"M{k}" for k in range(6)], 60.0, "mm")
    for ext in (".c3d", ".trc", ".csv", ".npz"):
        rankfill.write(m, SEEDS / f"small{ext}")
    for ext in (".trc", ".csv"):
        (SEEDS / f"small{ext}.filled").unlink(missing_ok=True)
    # BVH: the first 12 frames of a CMU conversion.
    txt = (shared / "bvh/mocap_data_utilities/07_01.bvh").read_text()
    hierarchy, motion = txt.split("MOTION", 1)
    lines = motion.strip("\n").splitlines()
    frames = [ln for ln in lines[2:] if ln.strip()][:12]
    (SEEDS / "walk.bvh").write_text(
        hierarchy + "MOTION\nFrames: 12\n" + lines[1] + "\n" + "\n".join(frames) + "\n"
    )
    # AMC + ASF: the first 8 frames.
    out, n_frame = [], 0
    for ln in (pkg / "07_01.amc").read_text().splitlines():
        if ln.strip().isdigit():
            n_frame += 1
            if n_frame > 8:
                break
        out.append(ln)
    (SEEDS / "walk.amc").write_text("\n".join(out) + "\n")
    shutil.copy(pkg / "07.asf", SEEDS / "walk.asf")
    hdr = [
        "NO_OF_FRAMES\t5",
        "NO_OF_CAMERAS\t7",
        "NO_OF_MARKERS\t2",
        "FREQUENCY\t120",
        "NO_OF_ANALOG\t0",
        "ANALOG_FREQUENCY\t0",
        "DESCRIPTION\t--",
        "TIME_STAMP\t2014-06-17, 08:53:44.000\t912.5",
        "DATA_INCLUDED\t3D",
        "MARKER_NAMES\tRKNE\tRANK",
        "TRAJECTORY_TYPES\tMeasured\tGap-filled",
        "Frame\tTime\tRKNE X\tRKNE Y\tRKNE Z\tRANK X\tRANK Y\tRANK Z",
    ]
    rows = [
        f"{i + 1}\t{i / 120:.5f}\t{1440 + i}.857\t2052.804\t474.694\t{1501 + i}.102\t2073.985\t"
        "102.815"
        for i in range(5)
    ]
    (SEEDS / "qtm.tsv").write_text("\n".join(hdr + rows) + "\n")
    nx = [
        "Trajectories",
        "100",
        ",,Sub:LASI,,,Sub:RASI,,,",
        "Frame,Sub Frame,X,Y,Z,X,Y,Z",
        ",,mm,mm,mm,mm,mm,mm",
    ]
    nx += [
        f"{i + 1},0,{-391.888 + i},-6180.01,1734.43,-378.647,{-6190.14 + i},1713.82"
        for i in range(6)
    ]
    (SEEDS / "nexus.csv").write_text("\n".join(nx) + "\n\n")


# ------------------------------------------------------------------------ cases
def make_cases(args):
    rng = random.Random(args.seed)
    N = args.per_format
    cases = []  # (fmt, name, ext, bytes, extra: dict name->bytes or None)

    def add(fmt, gen, ext, extra=None, cap=None):
        lst = list(gen)
        if cap and len(lst) > cap:
            lst = rng.sample(lst, cap)
        for name, b in lst:
            cases.append((fmt, name, ext, b, extra))

    c3ds = ["sample02.c3d", "small.c3d", "dec_type2a.c3d", "dynamic.c3d"]
    for s in c3ds:
        d = (SEEDS / s).read_bytes()
        stem = s.split(".")[0]
        share = N // len(c3ds)
        add(f"c3d/{stem}", truncations(d, rng, share // 5), ".c3d")
        add(f"c3d/{stem}", flips(d, rng, share // 5, 0, (d[0]) * 512 + 2048), ".c3d")
        add(f"c3d/{stem}", flips(d, rng, share // 10), ".c3d")
        add(f"c3d/{stem}", chunks(d, rng, share // 10), ".c3d")
        add(f"c3d/{stem}", c3d_specific(d, rng), ".c3d")
    for s, fmt, spec in [
        ("small.trc", "trc", trc_specific),
        ("small.csv", "csv", csv_specific),
        ("walk.bvh", "bvh", bvh_specific),
        ("qtm.tsv", "qtm", qtm_specific),
        ("nexus.csv", "nexus", nexus_specific),
    ]:
        d = (SEEDS / s).read_bytes()
        ext = Path(s).suffix
        add(fmt, truncations(d, rng, N // 6), ext)
        add(fmt, text_mutations(d, rng, N // 2), ext)
        add(fmt, flips(d, rng, N // 8), ext)
        add(fmt, chunks(d, rng, N // 10), ext)
        add(fmt, spec(d), ext)
    amc = (SEEDS / "walk.amc").read_bytes()
    asf = (SEEDS / "walk.asf").read_bytes()
    add("amc", truncations(amc, rng, N // 8), ".amc", {"walk.asf": asf})
    add("amc", text_mutations(amc, rng, N // 3), ".amc", {"walk.asf": asf})
    add("amc", flips(amc, rng, N // 10), ".amc", {"walk.asf": asf})
    for name, b in amc_specific(amc, asf):
        if name == "amc_asf_missing":
            cases.append(("amc", name, ".amc", amc, {}))
        elif name.startswith("ASF:"):
            cases.append(("asf", name[4:], ".amc", amc, {"walk.asf": b}))
        else:
            cases.append(("amc", name, ".amc", b, {"walk.asf": asf}))
    for name, b in truncations(asf, rng, N // 10):
        cases.append(("asf", "asf_" + name, ".amc", amc, {"walk.asf": b}))
    for name, b in text_mutations(asf, rng, N // 4):
        cases.append(("asf", "asf_" + name, ".amc", amc, {"walk.asf": b}))
    npz = (SEEDS / "small.npz").read_bytes()
    add("npz", truncations(npz, rng, N // 6), ".npz")
    add("npz", flips(npz, rng, N // 6), ".npz")
    add("npz", npz_specific(npz, rng), ".npz")
    for ext in [".c3d", ".trc", ".csv", ".bvh", ".amc", ".tsv", ".npz"]:
        cases.append(
            ("empty", "empty" + ext, ext, b"", {"walk.asf": asf} if ext == ".amc" else None)
        )
        cases.append(("dir", "dir" + ext, ext, None, None))
    if args.only:
        cases = [c for c in cases if c[0].startswith(args.only)]
    if args.match:
        cases = [c for c in cases if args.match in c[1]]
    return cases


# ------------------------------------------------------------------------ running
def child_step(step, path: Path, outdir: Path, res_file: Path):
    resource.setrlimit(resource.RLIMIT_AS, (AS_LIMIT, AS_LIMIT))
    fd = os.open(str(res_file.with_suffix(".err")), os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    os.dup2(fd, 2)
    fo = os.open(str(res_file.with_suffix(".out")), os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    os.dup2(fo, 1)
    import warnings

    warnings.simplefilter("default")
    out = {}
    try:
        if step == "read":
            try:
                m = rankfill.read(path)
                pos = m.positions
                out = dict(
                    kind="ok",
                    frames=int(m.n_frames),
                    points=int(m.n_points),
                    nan=int(np.isnan(pos).sum()),
                    inf=int(np.isinf(pos).sum()),
                    absmax=float(np.nanmax(np.abs(pos))) if np.isfinite(pos).any() else None,
                    rate=float(m.frame_rate),
                    units=m.units,
                    names=list(m.point_names)[:50],
                )
            except RankfillError as e:
                out = dict(kind="error", type=type(e).__name__, msg=str(e))
            except MemoryError:
                out = dict(kind="memerr")
            except BaseException as e:
                out = dict(
                    kind="crash",
                    type=type(e).__name__,
                    msg=str(e)[:500],
                    tb=traceback.format_exc()[-3000:],
                )
        else:
            argv = (
                ["info", str(path)]
                if step == "info"
                else [
                    "fill",
                    str(path),
                    "-o",
                    str(outdir / ("out" + OUT_EXT.get(path.suffix.lower(), ".c3d"))),
                ]
            )
            code = 0
            try:
                app(argv, prog_name="rankfill")
            except SystemExit as e:
                code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
            except BaseException:
                traceback.print_exc()
                code = 1
            out = dict(kind="exit", code=code)
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        res_file.write_text(json.dumps(out))
        os._exit(0)


OUT_EXT = {
    ".c3d": ".c3d",
    ".trc": ".trc",
    ".csv": ".csv",
    ".npz": ".npz",
    ".bvh": ".npz",
    ".amc": ".npz",
    ".tsv": ".trc",
}


def run_step(step, path, outdir, res_file):
    t0 = time.monotonic()
    pid = os.fork()
    if pid == 0:
        try:
            child_step(step, path, outdir, res_file)
        finally:
            os._exit(3)
    deadline = t0 + TIMEOUT
    timed_out = False
    while True:
        wpid, status, ru = os.wait4(pid, os.WNOHANG)
        if wpid:
            break
        if time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            wpid, status, ru = os.wait4(pid, 0)
            timed_out = True
            break
        time.sleep(0.005)
    wall = time.monotonic() - t0
    try:
        r = json.loads(res_file.read_text())
    except Exception:
        r = {"kind": "died", "status": status}
    if timed_out:
        r = {"kind": "timeout"}
    err = (
        res_file.with_suffix(".err").read_text(errors="replace")
        if res_file.with_suffix(".err").exists()
        else ""
    )
    out_file = res_file.with_suffix(".out")
    out = out_file.read_text(errors="replace") if out_file.exists() else ""
    r.update(
        wall=round(wall, 3),
        cpu=round(ru.ru_utime + ru.ru_stime, 3),
        maxrss_mb=round(ru.ru_maxrss / 1024, 1),
        traceback="Traceback" in err,
        stderr=err[-1500:],
        # What the terminal would obey: escape sequences and bells from the file's strings.
        raw_control=any(c in err + out for c in "\x1b\x07\x9b"),
    )
    return r


def digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "folder"


def summarize(results: Path) -> None:
    """Print what the run flags, per format, and the cases read whose shape differs from the
    seed's (possible silent wrong answers)."""
    per: Counter[str] = Counter()
    flagged: dict[str, list[str]] = {}
    seed_shape: dict[str, tuple[int, int]] = {}
    for rec in map(json.loads, results.read_text().splitlines()):
        fmt = rec["fmt"].split("/")[0]
        per[fmt] += 1
        for step in ("read", "info", "fill"):
            x = rec.get(step)
            if not x:
                continue
            why = []
            if x["kind"] in ("crash", "timeout", "died", "memerr"):
                why.append(x["kind"])
            if x["kind"] == "exit" and x["code"] not in (0, 2):
                why.append(f"exit {x['code']}")
            if x["traceback"]:
                why.append("traceback")
            if x.get("raw_control"):
                why.append("raw control characters printed")
            if x["maxrss_mb"] > 800:
                why.append(f"RSS {x['maxrss_mb']} MB")
            if x["kind"] == "error" and rec["path"] not in x["msg"] and "walk.asf" not in x["msg"]:
                why.append("message without the file")
            for w in why:
                flagged.setdefault(f"{step}: {w}", []).append(f"{rec['fmt']} {rec['name']}")
        if rec["input_changed"]:
            flagged.setdefault("input changed", []).append(rec["name"])
        if any(".part" in o or o.startswith(".") for o in rec["outputs"]):
            flagged.setdefault("stray output", []).append(rec["name"])
        if rec.get("fill", {}).get("code") not in (0, None) and rec["outputs"]:
            flagged.setdefault("output after a failed fill", []).append(rec["name"])
        x = rec["read"]
        if x["kind"] == "ok":
            shape = (x["frames"], x["points"])
            seed_shape.setdefault(rec["fmt"], shape)  # the first case read is a near-copy
            if shape != seed_shape[rec["fmt"]]:
                flagged.setdefault("read, shape differs from the seed's", []).append(
                    f"{rec['fmt']} {rec['name']} {shape}"
                )
    print("cases per format:", dict(per), "total", sum(per.values()))
    for key, names in sorted(flagged.items()):
        print(f"{key}: {len(names)}  e.g. {names[:5]}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--per-format", type=int, default=80, help="mutations per seed format")
    ap.add_argument("--seed", type=int, default=1, help="random seed of the mutations")
    ap.add_argument("--no-fill", action="store_true", help="skip `rankfill fill`")
    ap.add_argument("--only", default=None, help="only the cases of this format (c3d, trc, ...)")
    ap.add_argument("--match", default=None, help="only the cases whose name contains this")
    ap.add_argument("--work", type=Path, default=WORK, help="scratch folder (emptied)")
    ap.add_argument(
        "--shared",
        type=Path,
        default=Path(os.environ.get("RANKFILL_SHARED_DATA", "../shared/data")),
        help="the shared data folder",
    )
    args = ap.parse_args()
    global SEEDS, CASES, OUT
    SEEDS, CASES, OUT = args.work / "seeds", args.work / "cases", args.work / "out"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        write_seeds(args.shared)
    cases = make_cases(args)
    shutil.rmtree(CASES, ignore_errors=True)
    shutil.rmtree(OUT, ignore_errors=True)
    results = args.work / "results.jsonl"
    t_start = time.monotonic()
    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    with open(results, "w") as rf:
        for i, (fmt, name, ext, data, extra) in enumerate(cases):
            cdir, odir = CASES / f"{i:05d}", OUT / f"{i:05d}"
            cdir.mkdir(parents=True)
            odir.mkdir(parents=True)
            stem = "walk" if ext == ".amc" else "input"
            path = cdir / (stem + ext)
            if data is None:
                path.mkdir()  # a folder named like a motion file
            else:
                path.write_bytes(data)
            for n, blob in (extra or {}).items():
                (cdir / n).write_bytes(blob)
            before = {p.name: digest(p) for p in cdir.iterdir()}
            rec: dict[str, Any] = {
                "i": i,
                "fmt": fmt,
                "name": name,
                "path": str(path),
                "size": -1 if data is None else len(data),
            }
            for step in ["read", "info"] + ([] if args.no_fill else ["fill"]):
                rec[step] = run_step(step, path, odir, CASES / f"{i:05d}.{step}.json")
            rec["input_changed"] = before != {p.name: digest(p) for p in cdir.iterdir()}
            rec["outputs"] = sorted(p.name for p in odir.iterdir())
            rf.write(json.dumps(rec) + "\n")
            rf.flush()
            if i % 100 == 0:
                print(f"{i}/{len(cases)} {time.monotonic() - t_start:.0f} s", flush=True)
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = cpu1.ru_utime + cpu1.ru_stime - cpu0.ru_utime - cpu0.ru_stime
    print(f"{len(cases)} cases, {time.monotonic() - t_start:.0f} s wall, {cpu:.0f} s CPU")
    summarize(results)


if __name__ == "__main__":
    main()
