"""A measured campaign of bad inputs through the CLI: every one is a clean error.

Each case feeds one command one bad input (a file, an option or a folder) and asserts:
exit code 1 or 2, an ``Error:`` message naming the file, option or field, no traceback,
and no partial output (the output does not exist afterwards, or an existing output is
byte-identical to before). Read-only outputs run in a child process that has given up
root's permission override.

Measured: 168 inputs tried (21 of them read-only outputs, one per writing command or more);
168 clean errors, no traceback (a case that still failed would be marked in KNOWN). The code
before the fault work (184ba3b), on the first 154: 97 clean, 23 tracebacks, 15 exit 0, 19 with
an unclear message or partial output. A full disk per command: tests/test_full_disk.py.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from survey_helpers import WEB_HEADER, build_dataset, web_rows, write_csv
from vaserender.cli import main
from vaserender.io import STANDARDISATION_FILE

WORKTREE = Path(__file__).resolve().parents[1]
GOOD = {"x": [0.1, 0.2, 0.3, 0.4, 0.5], "breaks": [0, 0, 0]}
GOOD_LINE = json.dumps(GOOD)
#: Given up by the child process of a read-only case, so that permissions apply to root too.
NO_OVERRIDE = ["setpriv", "--bounding-set", "-dac_override,-dac_read_search"]


@dataclass(frozen=True, kw_only=True)
class Case:
    """One bad input. In ``args``, ``{d}`` is the case's own folder and ``{w}`` the shared one."""

    name: str
    args: tuple[str, ...]
    names: str  # the message must contain this: the file, option or field at fault
    files: dict[str, bytes] = field(default_factory=dict)  # written under {d} first
    folders: tuple[str, ...] = ()  # made under {d} first
    keep: str | None = None  # an earlier output written under {d} first (it must stay byte-identical)
    read_only: str | None = None  # a folder under {d} made read-only (the case runs in a child process)
    report: bool = False  # `dataset verify`: its list of problems stands for the error message


def line(**changes) -> bytes:
    return (json.dumps({**GOOD, **changes}) + "\n").encode()


def text_line(text: str) -> bytes:
    return (text + "\n").encode()


def standardisation(change) -> bytes:
    table = json.loads(STANDARDISATION_FILE.read_text())
    change(table)
    return json.dumps(table, allow_nan=True).encode()


def first_measure(table: dict) -> dict:
    return next(iter(table["measures"].values()))


#: Genotype files that are wrong one way or another: name -> (bytes, what the message must name).
GENOTYPES = {
    "empty": (b"", "g.jsonl"),
    "binary": (b"\x00\xff\xfe\x80garbage\x00", "g.jsonl"),
    "bom-binary": (b"\xef\xbb\xbf\xff\xfe\x00", "g.jsonl"),
    "truncated": (GOOD_LINE[:25].encode(), "g.jsonl"),
    "huge-int-gene": (text_line('{"x": [1' + "0" * 400 + ', 0.2, 0.3, 0.4, 0.5], "breaks": [0, 0, 0]}'), "x[0]"),
    "huge-int-break": (text_line('{"x": [0.1, 0.2, 0.3, 0.4, 0.5], "breaks": [0, 1' + "0" * 30 + ', 0]}'), "breaks"),
    "nan-gene": (text_line('{"x": [NaN, 0.2, 0.3, 0.4, 0.5], "breaks": [0, 0, 0]}'), "x[0]"),
    "infinity-gene": (text_line('{"x": [0.1, Infinity, 0.3, 0.4, 0.5], "breaks": [0, 0, 0]}'), "x[1]"),
    "huge-finite-gene": (line(x=[0.1, 1e308, 0.3, 0.4, 0.5]), "x[1]"),
    "duplicate-key": (text_line('{"x": [0.1, 0.2, 0.3, 0.4, 0.5], "x": [0.5, 0.4, 0.3, 0.2, 0.1], '
                                '"breaks": [0, 0, 0]}'), "'x'"),
    "string-genes": (line(x="0.1 0.2"), "'x'"),
    "short-breaks": (line(breaks=[0]), "breaks"),
    "array-record": (text_line("[0.1, 0.2, 0.3, 0.4, 0.5]"), "g.jsonl"),
}
#: Ids that cannot name a file, for the commands that name files by id.
IDS = {
    "unsafe-id": (line(id="../escape"), "../escape"),
    "nul-id": (line(id="a\0b"), "id"),
    "absolute-id": (line(id="/tmp/abs"), "/tmp/abs"),
}
#: A weights file that is wrong: name -> (bytes, what the message must name).
WEIGHTS = {
    "empty": (b"", "w.json"),
    "binary": (b"\x89PNG\r\n\x1a\n\x00\x00", "w.json"),
    "nan": (b'{"smoothness": NaN}', "smoothness"),
    "huge-int": (b'{"smoothness": 1' + b"0" * 400 + b"}", "smoothness"),
    "huge-float": (b'{"smoothness": 1e308, "end_angles": 1e308}', "w.json"),
    "unknown-measure": (b'{"smoothnes": 1.0}', "smoothnes"),
    "duplicate-key": (b'{"smoothness": 1.0, "smoothness": 2.0}', "smoothness"),
    "list": (b"[1, 2, 3]", "w.json"),
    "string-weight": (b'{"smoothness": "high"}', "smoothness"),
}


def genotype_cases() -> list[Case]:
    cases = []
    for key, (content, names) in GENOTYPES.items():  # every one through `measure`
        cases.append(Case(name=f"measure-genotypes-{key}", args=("measure", "{d}/g.jsonl", "-o", "{d}/out"),
                          files={"g.jsonl": content}, names=names))
    commands = {
        "select": ("select", "{d}/g.jsonl", "--weights", "final", "-k", "1", "-o", "{d}/out"),
        "mesh": ("mesh", "{d}/g.jsonl", "-o", "{d}/out"),
        "render": ("render", "{d}/g.jsonl", "--quality", "draft", "--size", "32", "-o", "{d}/out"),
        "evolve": ("evolve", "--initial", "{d}/g.jsonl", "--generations", "1", "--population", "4", "--seed", "1",
                   "-o", "{d}/out"),
        "build": ("dataset", "build", "--genotypes", "{d}/g.jsonl", "--quality", "draft", "--size", "32",
                  "--quiet", "-o", "{d}/out"),
    }
    for command, args in commands.items():
        for key in ("binary", "huge-int-gene", "nan-gene", "duplicate-key", "truncated"):
            content, names = GENOTYPES[key]
            cases.append(Case(name=f"{command}-genotypes-{key}", args=args, files={"g.jsonl": content}, names=names))
        for key, (content, names) in IDS.items() if command in ("mesh", "render", "build") else ():
            cases.append(Case(name=f"{command}-genotypes-{key}", args=args, files={"g.jsonl": content}, names=names))
    for command in ("measure", "mesh", "dataset-build"):
        args = {"measure": ("measure", "{d}/g.jsonl", "-o", "{d}/out"), "mesh": ("mesh", "{d}/g.jsonl", "-o", "{d}/out"),
                "dataset-build": ("dataset", "build", "--genotypes", "{d}/g.jsonl", "--quiet", "-o", "{d}/out")}[command]
        cases.append(Case(name=f"{command}-genotypes-directory", args=args, folders=("g.jsonl",), names="g.jsonl"))
        cases.append(Case(name=f"{command}-genotypes-missing", args=args, names="g.jsonl"))
    cases.append(Case(name="measure-corrupt-parquet", args=("measure", "{d}/g.parquet", "-o", "{d}/out"),
                      files={"g.parquet": b"PAR1\x00\x01garbage"}, names="g.parquet"))
    cases.append(Case(name="measure-existing-output-kept", args=("measure", "{d}/g.jsonl", "-o", "{d}/m.jsonl"),
                      files={"g.jsonl": GENOTYPES["nan-gene"][0]}, keep="m.jsonl", names="x[0]"))
    return cases


def weights_cases() -> list[Case]:
    cases = []
    for key, (content, names) in WEIGHTS.items():
        cases.append(Case(name=f"measure-weights-{key}", args=("measure", "{w}/good.jsonl", "--weights", "{d}/w.json",
                                                               "-o", "{d}/out"), files={"w.json": content}, names=names))
    for key in ("nan", "unknown-measure"):
        content, names = WEIGHTS[key]
        cases += [
            Case(name=f"evolve-weights-{key}", args=("evolve", "--weights", "{d}/w.json", "--generations", "1",
                                                     "--population", "4", "--seed", "1", "-o", "{d}/out"),
                 files={"w.json": content}, names=names),
            Case(name=f"select-weights-{key}", args=("select", "{w}/good.jsonl", "--weights", "{d}/w.json", "-o",
                                                     "{d}/out"), files={"w.json": content}, names=names),
            Case(name=f"build-weights-{key}", args=("dataset", "build", "--random", "2", "--weights", "{d}/w.json",
                                                    "--quality", "draft", "--size", "32", "--quiet", "-o", "{d}/out"),
                 files={"w.json": content}, names=names),
        ]
    cases += [
        Case(name="measure-weights-typo-preset", args=("measure", "{w}/good.jsonl", "--weights", "fnal", "-o",
                                                       "{d}/out"), names="fnal"),
        Case(name="measure-weights-directory", args=("measure", "{w}/good.jsonl", "--weights", "{d}/w.json", "-o",
                                                     "{d}/out"), folders=("w.json",), names="w.json"),
    ]
    for key, change in {
        "nan-std": lambda t: first_measure(t).__setitem__("std", float("nan")),
        "negative-std": lambda t: first_measure(t).__setitem__("std", -1.0),
        "missing-measures": lambda t: t.pop("measures"),
    }.items():
        cases.append(Case(name=f"measure-standardisation-{key}", args=(
            "measure", "{w}/good.jsonl", "--standardisation", "{d}/s.json", "-o", "{d}/out"),
            files={"s.json": standardisation(change)}, names="s.json"))
    cases.append(Case(name="measure-standardisation-empty", args=(
        "measure", "{w}/good.jsonl", "--standardisation", "{d}/s.json", "-o", "{d}/out"),
        files={"s.json": b""}, names="s.json"))
    return cases


def option_cases() -> list[Case]:
    build = ("dataset", "build", "--random", "2", "--quality", "draft", "--size", "32", "--quiet", "-o", "{d}/out")
    render = ("render", "{w}/good.jsonl", "--quality", "draft", "-o", "{d}/out")
    return [
        Case(name="sample-count-zero", args=("sample", "-n", "0", "--seed", "1", "-o", "{d}/out"), names="--count"),
        Case(name="sample-seed-negative", args=("sample", "-n", "2", "--seed", "-1", "-o", "{d}/out"), names="--seed"),
        Case(name="sample-output-directory", args=("sample", "-n", "2", "--seed", "1", "-o", "{d}/out"),
             folders=("out.jsonl",), names="out.jsonl"),
        Case(name="sample-output-under-file", args=("sample", "-n", "2", "--seed", "1", "-o", "{d}/f/out"),
             files={"f": b"a file"}, names="f"),
        Case(name="select-threshold-nan", args=("select", "{w}/good.jsonl", "--threshold", "nan", "-o", "{d}/out"),
             names="threshold"),
        Case(name="evolve-descriptors-bogus", args=("evolve", "--method", "map-elites", "--descriptors", "bogus,taper",
                                                    "--iterations", "1", "--seed", "1", "-o", "{d}/out"),
             names="bogus"),
        Case(name="evolve-cells-words", args=("evolve", "--method", "map-elites", "--cells", "a,b", "--iterations", "1",
                                              "--seed", "1", "-o", "{d}/out"), names="--cells"),
        Case(name="render-size-8", args=(*render, "--size", "8"), names="--size"),
        Case(name="render-size-huge", args=(*render, "--size", "100000"), names="--size"),
        Case(name="render-studio-unknown", args=(*render, "--size", "32", "--studio", "nope"), names="nope"),
        Case(name="render-quality-unknown", args=("render", "{w}/good.jsonl", "--quality", "ultra", "--size", "32",
                                                  "-o", "{d}/out"), names="ultra"),
        Case(name="render-studio-binary-toml", args=(*render, "--size", "32", "--studio", "{d}/s.toml"),
             files={"s.toml": b"\xff\xfe\x00\x01binary"}, names="s.toml"),
        Case(name="render-studio-bad-toml", args=(*render, "--size", "32", "--studio", "{d}/s.toml"),
             files={"s.toml": b"[camera\nfov = "}, names="s.toml"),
        Case(name="build-studio-unknown", args=(*build, "--studio", "nope"), names="nope"),
        Case(name="build-quality-unknown", args=("dataset", "build", "--random", "2", "--quality", "ultra", "--quiet",
                                                 "-o", "{d}/out"), names="ultra"),
        Case(name="build-size-tiny", args=("dataset", "build", "--random", "2", "--size", "3", "--quiet", "-o",
                                           "{d}/out"), names="size"),
        Case(name="build-formats-bogus", args=(*build, "--formats", "imagefolder,bogus"), names="bogus"),
        Case(name="build-shard-size-bogus", args=(*build, "--webdataset", "--shard-size", "12XB"), names="shard"),
        Case(name="build-scheduler-bogus", args=(*build, "--scheduler", "not-an-address"), names="--scheduler"),
        Case(name="build-seed-too-wide", args=(*build, "--seed", str(2**64)), names="--seed"),
        Case(name="build-config-binary", args=("dataset", "build", "{d}/job.toml", "--quiet", "-o", "{d}/out"),
             files={"job.toml": b"\x00\xff\xfe\x89"}, names="job.toml"),
        Case(name="build-config-bom", args=("dataset", "build", "{d}/job.toml", "--quiet", "-o", "{d}/out"),
             files={"job.toml": b"\xef\xbb\xbf\xff\xfe"}, names="job.toml"),
        Case(name="build-config-seed-float", args=("dataset", "build", "{d}/job.toml", "--quiet", "-o", "{d}/out"),
             files={"job.toml": b'seed = 2e19\nquality = "draft"\nsize = 32\n[[sources]]\nkind = "random"\n'
                                b"count = 2\n"}, names="seed"),
        Case(name="build-config-seed-huge-int", args=("dataset", "build", "{d}/job.toml", "--quiet", "-o", "{d}/out"),
             files={"job.toml": b'seed = 99999999999999999999\nquality = "draft"\nsize = 32\n'}, names="job.toml"),
        Case(name="build-config-unknown-key", args=("dataset", "build", "{d}/job.toml", "--quiet", "-o", "{d}/out"),
             files={"job.toml": b'sede = 3\nquality = "draft"\nsize = 32\n[[sources]]\nkind = "random"\n'
                                b"count = 2\n"}, names="sede"),
        Case(name="build-config-empty", args=("dataset", "build", "{d}/job.toml", "--quiet", "-o", "{d}/out"),
             files={"job.toml": b""}, names="job.toml"),
        Case(name="build-config-directory", args=("dataset", "build", "{d}/job.toml", "--quiet", "-o", "{d}/out"),
             folders=("job.toml",), names="job.toml"),
        Case(name="build-output-is-file", args=build, files={"out": b"a file"}, keep="out",
             names="out"),
        Case(name="calibrate-count-small", args=("calibrate", "-n", "10", "-o", "{d}/out"), names="--count"),
        Case(name="calibrate-output-directory", args=("calibrate", "-n", "1000", "-o", "{d}/out"), folders=("out.json",), names="out.json"),
        Case(name="bench-diversity-repeated-seeds", args=("bench", "diversity", "--seeds", "1,1", "--generations", "1",
                                                          "-k", "2"), names="seeds"),
        Case(name="bench-diversity-word-seed", args=("bench", "diversity", "--seeds", "1,x", "--generations", "1",
                                                     "-k", "2"), names="--seeds"),
        Case(name="bench-diversity-descriptor", args=("bench", "diversity", "--seeds", "1", "--descriptors", "bogus",
                                                      "--generations", "1", "-k", "2"), names="bogus"),
        Case(name="bench-diversity-sheets-file", args=("bench", "diversity", "--seeds", "1", "--generations", "1",
                                                       "-k", "2", "--sheets", "{d}/s"), files={"s": b"file"},
             keep="s", names="s"),
    ]


def dataset_cases() -> list[Case]:
    verify = ("dataset", "verify", "{d}/ds")
    kit = ("survey", "kit", "{w}/ds", "--trials", "4", "-o", "{d}/out")
    return [
        Case(name="verify-missing", args=verify, names="ds"),
        Case(name="verify-file", args=verify, files={"ds": b"x"}, keep="ds", names="ds"),
        Case(name="verify-empty-folder", args=verify, folders=("ds",), names="ds", report=True),
        Case(name="verify-binary-manifest", args=verify, files={"ds/checksums.sha256": b"\xff\x00\xfe"}, names="ds",
             report=True),
        Case(name="kit-dataset-missing", args=("survey", "kit", "{d}/ds", "-o", "{d}/out"), names="ds"),
        Case(name="kit-dataset-empty", args=("survey", "kit", "{d}/ds", "-o", "{d}/out"), folders=("ds",), names="ds"),
        Case(name="kit-texts-binary", args=(*kit, "--texts", "{d}/t.html"), files={"t.html": b"\xff\xfe\x00"},
             names="t.html"),
        Case(name="kit-texts-missing", args=(*kit, "--texts", "{d}/t.html"), names="t.html"),
        Case(name="kit-split-bogus", args=(*kit, "--split", "bogus"), names="bogus"),
        Case(name="kit-redirect-script", args=(*kit, "--web", "--redirect", "javascript:alert(1)"), names="--redirect"),
        Case(name="kit-trials-huge", args=("survey", "kit", "{w}/ds", "--trials", str(10**30), "-o", "{d}/out"),
             names="trials"),
    ]


def survey_cases(world_rows: list[list[str]]) -> list[Case]:
    def csv_bytes(rows, header=WEB_HEADER) -> bytes:
        return ("\n".join(",".join(map(str, r)) for r in [header, *rows]) + "\n").encode()

    def changed(column: str, value: str) -> bytes:
        rows = [list(r) for r in world_rows]
        rows[1][WEB_HEADER.index(column)] = value
        return csv_bytes(rows)

    ingest = ("survey", "ingest", "{d}/a.csv", "--kit", "{w}/kit", "-o", "{d}/out")
    simulate = ("survey", "simulate", "--truth", "{d}/t.csv", "--runs", "2", "-o", "{d}/out")
    fit = ("weights", "fit", "{d}/r", "-o", "{d}/out")
    cases = [
        Case(name="ingest-empty", args=ingest, files={"a.csv": b""}, names="a.csv"),
        Case(name="ingest-binary", args=ingest, files={"a.csv": b"\x00\xff\xfe\x89PNG"}, names="a.csv"),
        Case(name="ingest-header-only", args=ingest, files={"a.csv": csv_bytes([])}, names="a.csv"),
        Case(name="ingest-missing-column", args=ingest, files={"a.csv": csv_bytes(
            [r[1:] for r in world_rows], WEB_HEADER[1:])}, names="participant"),
        Case(name="ingest-truncated", args=ingest, files={"a.csv": csv_bytes(world_rows)[:-40]}, names="a.csv"),
        Case(name="ingest-nan-ms", args=ingest, files={"a.csv": changed("response_ms", "nan")}, names="response_ms"),
        Case(name="ingest-huge-ms", args=ingest, files={"a.csv": changed("response_ms", "1" + "0" * 400)},
             names="response_ms"),
        Case(name="ingest-huge-trial", args=ingest, files={"a.csv": changed("trial", "1" + "0" * 30)}, names="trial"),
        Case(name="ingest-nul-participant", args=ingest, files={"a.csv": changed("participant", "P\0")},
             names="participant"),
        Case(name="ingest-position", args=ingest, files={"a.csv": changed("chosen_position", "Z")},
             names="chosen_position"),
        Case(name="ingest-answers-directory", args=ingest, folders=("a.csv",), names="a.csv"),
        Case(name="ingest-kit-missing", args=("survey", "ingest", "{d}/a.csv", "--kit", "{d}/kit", "-o", "{d}/out"),
             files={"a.csv": csv_bytes(world_rows)}, names="kit"),
        Case(name="ingest-kit-tampered", args=("survey", "ingest", "{d}/a.csv", "--kit", "{d}/kit", "-o", "{d}/out"),
             files={"a.csv": csv_bytes(world_rows), "kit/kit.json": b'{"kit_id": 3, "items": "none"}'}, names="kit"),
        Case(name="ingest-kit-binary", args=("survey", "ingest", "{d}/a.csv", "--kit", "{d}/kit", "-o", "{d}/out"),
             files={"a.csv": csv_bytes(world_rows), "kit/kit.json": b"\xff\x00"}, names="kit.json"),
        Case(name="simulate-empty", args=simulate, files={"t.csv": b""}, names="t.csv"),
        Case(name="simulate-binary", args=simulate, files={"t.csv": b"\xff\xfe\x00\x00"}, names="t.csv"),
        Case(name="simulate-nan-score", args=simulate, files={"t.csv": b"item_id,score\na,1\nb,nan\nc,2\nd,3\n"},
             names="score"),
        Case(name="simulate-word-score", args=simulate, files={"t.csv": b"item_id,score\na,1\nb,x\nc,2\nd,3\n"},
             names="score"),
        Case(name="simulate-duplicate-id", args=simulate, files={"t.csv": b"item_id,score\na,1\na,2\nc,2\nd,3\n"},
             names="item_id"),
        Case(name="simulate-missing-column", args=simulate, files={"t.csv": b"item,score\na,1\nb,2\nc,2\nd,3\n"},
             names="item_id"),
        Case(name="simulate-directory", args=simulate, folders=("t.csv",), names="t.csv"),
        Case(name="fit-missing", args=fit, names="r"),
        Case(name="fit-empty-folder", args=fit, folders=("r",), names="r"),
        Case(name="fit-results-binary", args=fit, files={"r/results.json": b"\xff\x00", "r/items.jsonl": b""},
             names="r"),
        Case(name="fit-results-wrong-types", args=fit, files={"r/results.json": b'{"counts": 3, "kit_id": [1]}',
                                                               "r/items.jsonl": b"[1]\n"}, names="r"),
        Case(name="fit-measures-bogus", args=("weights", "fit", "{w}/results", "--measures", "smoothness,bogus", "-o",
                                              "{d}/out"), names="bogus"),
    ]
    return cases


def read_only_cases() -> list[Case]:
    ro = "{d}/ro"
    map_elites = ("evolve", "--method", "map-elites", "--iterations", "1", "--emitters", "1", "--batch-size", "4",
                  "--seed", "1")
    render = ("render", "{w}/good.jsonl", "--quality", "draft", "--size", "32", "--threads", "1", "-o")
    return [
        Case(name="ro-sample", args=("sample", "-n", "2", "--seed", "1", "-o", f"{ro}/v.jsonl"), read_only="ro", names="ro/v.jsonl"),
        Case(name="ro-measure", args=("measure", "{w}/good.jsonl", "-o", f"{ro}/m.jsonl"), read_only="ro", names="ro/m.jsonl"),
        Case(name="ro-evolve", args=("evolve", "--generations", "1", "--population", "4", "--seed", "1", "-o",
                                     f"{ro}/e.jsonl"), read_only="ro", names="ro/e"),
        Case(name="ro-build", args=("dataset", "build", "--random", "2", "--quality", "draft", "--size", "32",
                                    "--quiet", "-o", f"{ro}/ds"), read_only="ro", names="ro"),
        Case(name="ro-kit", args=("survey", "kit", "{w}/ds", "--trials", "4", "-o", f"{ro}/kit"), read_only="ro", names="ro"),
        Case(name="ro-simulate", args=("survey", "simulate", "--truth", "{w}/truth.csv", "--runs", "2", "-o",
                                       f"{ro}/s.json"), read_only="ro", names="ro/s.json"),
        Case(name="ro-fit-plot", args=("weights", "fit", "{w}/results", "-o", "{d}/w.json", "--plot", f"{ro}/p.png"),
             files={"w.json": b'{"smoothness": 1.0}'}, keep="w.json", read_only="ro",
             names="ro/p.png"),
        Case(name="ro-fit", args=("weights", "fit", "{w}/results", "-o", f"{ro}/w.json"), read_only="ro",
             names="ro/w.json"),
        Case(name="ro-select", args=("select", "{w}/good.jsonl", "--weights", "final", "-k", "2", "-o", f"{ro}/s.jsonl"),
             read_only="ro", names="ro/s.jsonl"),
        Case(name="ro-select-sheet", args=("select", "{w}/good.jsonl", "--weights", "final", "-k", "2", "-o",
                                           "{d}/s.jsonl", "--sheet", f"{ro}/s.png"), keep="s.jsonl", read_only="ro",
             names="ro/s.png"),
        Case(name="ro-calibrate", args=("calibrate", "-n", "1000", "-o", f"{ro}/c.json"), read_only="ro",
             names="ro/c.json"),
        Case(name="ro-map-elites", args=(*map_elites, "-o", f"{ro}/a.jsonl"), read_only="ro", names="ro/a"),
        Case(name="ro-map-elites-plot", args=(*map_elites, "-o", "{d}/a.jsonl", "--plot", f"{ro}/a.png"),
             keep="a.jsonl", read_only="ro", names="ro/a.png"),
        Case(name="ro-mesh", args=("mesh", "{w}/good.jsonl", "-o", f"{ro}/meshes"), read_only="ro", names="ro"),
        Case(name="ro-mesh-into", args=("mesh", "{w}/good.jsonl", "-o", ro), read_only="ro",
             names="ro: Permission denied"),
        Case(name="ro-render", args=(*render, f"{ro}/images"), read_only="ro", names="ro/images"),
        Case(name="ro-render-into", args=(*render, ro), read_only="ro", names="ro"),
        Case(name="ro-ingest", args=("survey", "ingest", "{w}/P0.csv", "--kit", "{w}/kit", "-o", f"{ro}/results"),
             read_only="ro", names="ro/results"),
        Case(name="ro-reproduce", args=("reproduce", "--quick", "-o", f"{ro}/r.json"), read_only="ro",
             names="ro/r.json"),
        Case(name="ro-reproduce-sheets", args=("reproduce", "--quick", "--sheets", f"{ro}/sheets"), read_only="ro",
             names="ro/sheets"),
        Case(name="ro-bench-sheets", args=("bench", "diversity", "--seeds", "1", "--generations", "2", "-k", "2",
                                           "--sheets", f"{ro}/sheets"), read_only="ro", names="ro/sheets"),
    ]


#: The suffix a command's output file needs (the others write folders).
SUFFIXES = {"sample": ".jsonl", "measure": ".jsonl", "select": ".jsonl", "evolve": ".jsonl", "calibrate": ".json",
            "simulate": ".json", "fit": ".json"}


def all_cases(world_rows: list[list[str]]) -> list[Case]:
    cases = [*genotype_cases(), *weights_cases(), *option_cases(), *dataset_cases(), *survey_cases(world_rows),
             *read_only_cases()]
    suffix = {case.name: SUFFIXES.get(case.args[0], SUFFIXES.get(case.args[1], "")) for case in cases}
    return [replace(case, args=tuple(a + suffix[case.name] if a == "{d}/out" else a for a in case.args))
            for case in cases]


# ----------------------------------------------------------------- running a case


@dataclass(frozen=True, kw_only=True)
class Outcome:
    code: int
    output: str
    traceback: bool
    left: list[str]  # files the case added, changed or removed


def snapshot(folder: Path) -> dict[str, bytes | None]:
    """Every path under ``folder``: a file's bytes, None for a folder."""
    return {p.relative_to(folder).as_posix(): None if p.is_dir() else p.read_bytes() for p in folder.rglob("*")}


def prepare(case: Case, folder: Path) -> None:
    folder.mkdir(parents=True)
    for rel, content in case.files.items():
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        (folder / rel).write_bytes(content)
    for rel in case.folders:
        (folder / rel).mkdir(parents=True)
    if case.keep and case.keep not in case.files:
        (folder / case.keep).write_bytes(b"an earlier output\n")
    if case.read_only:
        (folder / case.read_only).mkdir(exist_ok=True)
        (folder / case.read_only).chmod(0o555)


def run_case(case: Case, folder: Path, world: Path, *, pythonpath: Path | None = None) -> Outcome:
    """Run ``case`` in ``folder``: in this process, or in a child process importing ``pythonpath``."""
    prepare(case, folder)
    before = snapshot(folder)
    args = [a.replace("{d}", str(folder)).replace("{w}", str(world)) for a in case.args]
    if case.read_only or pythonpath is not None:
        prefix = NO_OVERRIDE if case.read_only and os.geteuid() == 0 else []
        env = {**os.environ, "PYTHONPATH": f"{pythonpath or WORKTREE}{os.pathsep}{WORKTREE / 'tests'}"}
        proc = subprocess.run([*prefix, sys.executable, "-c", "from vaserender.cli import main; main()", *args], capture_output=True,
                              text=True, env=env, timeout=600, errors="replace", cwd=folder)
        code, output, raised = proc.returncode, proc.stdout + proc.stderr, False
    else:
        result = CliRunner().invoke(main, args)
        code, output = result.exit_code, result.output
        raised = result.exception is not None and not isinstance(result.exception, SystemExit)
    if case.read_only:
        (folder / case.read_only).chmod(0o755)
    after = snapshot(folder)
    left = sorted(rel for rel in before.keys() | after.keys() if before.get(rel, 0) != after.get(rel, 0))
    return Outcome(code=code, output=output, traceback=raised or "Traceback (most recent call last)" in output,
                   left=left)


def clean(case: Case, outcome: Outcome) -> bool:
    said = "problems" in outcome.output.splitlines()[0] if case.report else "Error:" in outcome.output
    return (outcome.code in (1, 2) and not outcome.traceback and not outcome.left and said
            and case.names in outcome.output and len(outcome.output.strip().splitlines()) <= 30)


# ----------------------------------------------------------------- the shared world


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> Path:
    """A genotype file, a tiny dataset, its kit, one participant's answers, a results folder, a truth table."""
    tmp = tmp_path_factory.mktemp("world")
    (tmp / "good.jsonl").write_text("".join(json.dumps({**GOOD, "x": [0.1 * i, 0.2, 0.3, 0.4, 0.5]}) + "\n"
                                            for i in range(1, 5)))
    build_dataset(tmp, count=6)
    runner = CliRunner()
    assert runner.invoke(main, ["survey", "kit", str(tmp / "ds"), "--trials", "12", "-o", str(tmp / "kit")]).exit_code == 0
    kit = json.loads((tmp / "kit" / "kit.json").read_text())
    utility = {it["image_id"]: it["standardised"]["smoothness"] for it in kit["items"]}
    files = [write_csv(tmp / f"P{p}.csv", WEB_HEADER, web_rows(kit, participant=f"P{p}", utility=utility,
                                                                rng=np.random.default_rng(p))) for p in range(4)]
    result = runner.invoke(main, ["survey", "ingest", *map(str, files), "--kit", str(tmp / "kit"), "-o",
                                  str(tmp / "results")])
    assert result.exit_code == 0, result.output
    (tmp / "truth.csv").write_text("item_id,score\n" + "".join(f"{it['image_id']},{i}\n"
                                                                for i, it in enumerate(kit["items"])))
    return tmp


def world_rows() -> list[list[str]]:
    """Answer rows shaped like the world's (ids made up, so they are not valid against the kit unless read from it)."""
    return [["P1", "kit", "7", "adaptive", "no", str(n), "a", "b", "c", "d", "A", "a", "900", "", ""]
            for n in range(1, 4)]


def kit_rows(world: Path) -> list[list[str]]:
    kit = json.loads((world / "kit" / "kit.json").read_text())
    utility = {it["image_id"]: 0.0 for it in kit["items"]}
    return [[str(v) for v in row] for row in web_rows(kit, participant="Q1", utility=utility,
                                                        rng=np.random.default_rng(9))]


CASE_NAMES = [case.name for case in all_cases(world_rows())]
#: Cases still failing, in code changed elsewhere at the moment: name -> why.
KNOWN: dict[str, str] = {}  # case name -> why it still fails (marked xfail, strict)


@pytest.fixture(scope="module")
def cases(world) -> dict[str, Case]:
    return {case.name: case for case in all_cases(kit_rows(world))}


def test_the_campaign_is_broad():
    names = CASE_NAMES
    assert len(names) >= 80 and len(set(names)) == len(names)
    commands = {case.args[0] if case.args[0] not in ("dataset", "survey", "weights", "bench") else
                " ".join(case.args[:2]) for case in all_cases(world_rows())}
    assert commands >= {"sample", "measure", "evolve", "select", "mesh", "render", "dataset build", "dataset verify",
                        "survey kit", "survey ingest", "survey simulate", "weights fit", "calibrate",
                        "bench diversity"}


@pytest.mark.parametrize("name", [pytest.param(name, marks=pytest.mark.xfail(reason=KNOWN[name], strict=True))
                                  if name in KNOWN else name for name in CASE_NAMES])
def test_bad_input_is_a_clean_error(name, cases, world, tmp_path):
    case = cases[name]
    if case.read_only and os.geteuid() == 0 and shutil.which("setpriv") is None:
        pytest.skip("running as root without setpriv: permissions cannot be made to apply")
    outcome = run_case(case, tmp_path / "case", world)
    assert clean(case, outcome), outcome
