"""The error policy: user errors are one line and exit 1; anything else is a bug with a traceback."""

from __future__ import annotations

import json
import os
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

import vaserender
from vaserender import io
from vaserender.cli import main
from vaserender.cli.common import BUG_EXIT
from vaserender.errors import GenotypeError, InputError, InvalidRows, VaserenderError
from vaserender.search import ga

WORKTREE = Path(__file__).resolve().parents[1]
GOOD = {"x": [0.1, 0.2, 0.3, 0.4, 0.5], "breaks": [0, 0, 0]}


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def run_cli(code: str, *, cwd: Path, prefix: list[str] = ()) -> subprocess.CompletedProcess:
    """Run ``code`` (which calls the CLI) in a fresh interpreter that imports this copy of vaserender."""
    env = {**os.environ, "PYTHONPATH": str(WORKTREE)}
    return subprocess.run([*prefix, sys.executable, "-c", code], capture_output=True, text=True, cwd=cwd, env=env)


def write_lines(path: Path, lines: list[str]) -> Path:
    path.write_text("".join(line + "\n" for line in lines), encoding="utf-8")
    return path


def test_user_errors_are_not_value_errors():
    assert not issubclass(VaserenderError, ValueError)
    assert issubclass(GenotypeError, InputError) and issubclass(InputError, VaserenderError)


def test_input_error_composes_its_message_from_the_attributes():
    err = InputError("must be finite, got nan", file=Path("v.jsonl"), line=3, field="x[2]")
    assert str(err) == "v.jsonl, line 3: field 'x[2]' must be finite, got nan"
    assert str(InputError("no such file", file="v.jsonl")) == "v.jsonl: no such file"
    assert str(InputError("unknown weights 'w'")) == "unknown weights 'w'"
    located = GenotypeError("is missing", index=4, field="breaks")
    assert str(located) == "genotype 4: field 'breaks' is missing"
    moved = located.at(file="v.jsonl", line=7)
    assert (type(moved), moved.index, moved.field, moved.line) == (GenotypeError, 4, "breaks", 7)
    assert str(moved) == "v.jsonl, line 7: field 'breaks' is missing" and located.line is None


def test_errors_survive_pickling():
    """Build workers may send errors to another process."""
    err = GenotypeError("must be finite, got inf", file="a.jsonl", line=2, field="x[0]", index=1)
    back = pickle.loads(pickle.dumps(err))
    assert (type(back), back.file, back.line, back.field, back.index, str(back)) == (
        GenotypeError, Path("a.jsonl"), 2, "x[0]", 1, str(err))
    rows = InvalidRows("invalid rows", errors=[InputError(f"bad {i}", file="r.csv", line=i + 2) for i in range(25)],
                       shown=20)
    assert str(pickle.loads(pickle.dumps(rows))) == str(rows)
    assert str(rows).startswith("25 invalid rows:\n  r.csv, line 2: bad 0") and str(rows).endswith("... and 5 more")
    assert "line 21: bad 19" in str(rows) and "line 22: bad 20" not in str(rows)


def test_genotype_file_error_carries_file_line_and_field(tmp_path):
    bad = dict(GOOD, x=[0.1, 0.2, "high", 0.4, 0.5])
    path = write_lines(tmp_path / "v.jsonl", [json.dumps(GOOD), "", json.dumps(bad)])
    with pytest.raises(InputError) as caught:
        io.read_genotypes(path)
    err = caught.value
    assert (err.file, err.line, err.field) == (path, 3, "x[2]")
    assert str(err) == f"{path}, line 3: field 'x[2]' must be a number, got 'high'"


def test_repeated_id_names_both_lines(tmp_path):
    rec = json.dumps(dict(GOOD, id="a"))
    path = write_lines(tmp_path / "v.jsonl", [rec, json.dumps(dict(GOOD, id="b")), rec])
    with pytest.raises(InputError) as caught:
        io.read_genotypes(path)
    assert (caught.value.line, caught.value.field) == (3, "id") and "repeats line 1" in str(caught.value)


def test_user_error_is_one_line_exit_1(tmp_path):
    path = write_lines(tmp_path / "v.jsonl", [json.dumps(GOOD), json.dumps(GOOD), json.dumps(dict(GOOD, breaks=[0, 1, 0]))])
    res = invoke("measure", path, "-o", tmp_path / "m.jsonl")
    assert res.exit_code == 1
    assert res.stderr == f"Error: {path}, line 3: field 'breaks[1]' = 1 is out of range; allowed 0 or 18..33\n"
    assert "Traceback" not in res.output and not (tmp_path / "m.jsonl").exists()


def test_click_usage_errors_keep_exit_2():
    res = invoke("sample", "-n", "3", "--no-such-option")
    assert res.exit_code == 2 and "No such option" in res.stderr and "Traceback" not in res.stderr


def test_bug_inside_evolution_shows_traceback_and_how_to_report(tmp_path, monkeypatch):
    def broken(rng, first, second):
        raise ValueError("operands could not be broadcast together")  # what a NumPy slip looks like

    monkeypatch.setattr(ga, "crossover", broken)
    res = invoke("evolve", "--seed", 1, "--generations", 2, "-o", tmp_path / "e.jsonl")
    assert res.exit_code == BUG_EXIT == 70
    err = res.stderr
    assert err.startswith("Traceback (most recent call last):")
    assert "in broken" in err and "ValueError: operands could not be broadcast together" in err
    report = err.rstrip("\n").splitlines()[-1]
    assert f"bug in vaserender {vaserender.__version__}" in report
    assert f"`vaserender evolve --seed 1 --generations 2 -o {tmp_path / 'e.jsonl'}`" in report
    assert not any(line.startswith("Error:") for line in err.splitlines()) and not (tmp_path / "e.jsonl").exists()


def test_bug_in_a_real_process_exits_non_zero_with_traceback(tmp_path):
    code = ("import vaserender.search.ga as ga\n"
            "def broken(*args): return [][1]\n"
            "ga.crossover = broken\n"
            "from vaserender.cli import main\n"
            "main(['evolve', '--seed', '1', '--generations', '2', '-o', 'e.jsonl'], prog_name='vaserender')\n")
    out = run_cli(code, cwd=tmp_path)
    assert out.returncode == BUG_EXIT
    assert "Traceback" in out.stderr and "IndexError: list index out of range" in out.stderr
    assert out.stderr.rstrip().splitlines()[-1].startswith("This is a bug in vaserender")


def test_read_only_output_folder_is_one_line_naming_the_path(tmp_path):
    """A permission error on the output is a user error naming the output, not the temporary file."""
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    prefix = []
    if os.geteuid() == 0:  # root ignores permissions unless it gives up the capability to
        if shutil.which("setpriv") is None:
            pytest.skip("running as root without setpriv: permissions cannot be made to apply")
        prefix = ["setpriv", "--bounding-set", "-dac_override,-dac_read_search"]
    code = "from vaserender.cli import main; main(['sample', '-n', '3', '--seed', '1', '-o', 'ro/v.jsonl'])"
    out = run_cli(code, cwd=tmp_path, prefix=prefix)
    assert out.returncode == 1, out.stderr
    assert out.stderr == "Error: ro/v.jsonl: Permission denied\n"
    assert list(folder.iterdir()) == []


def test_missing_output_parent_that_is_a_file_names_the_path(tmp_path):
    (tmp_path / "f").write_text("not a folder")
    res = invoke("sample", "-n", 3, "--seed", 1, "-o", tmp_path / "f" / "v.jsonl")
    assert res.exit_code == 1
    assert res.stderr == f"Error: {tmp_path / 'f'}: Not a directory\n"


# ----------------------------------------------------------------- bad inputs that used to raise a traceback


def assert_clean(res, code: int, *needles: str) -> None:
    assert res.exit_code == code, res.output
    assert "Traceback" not in res.output and "This is a bug" not in res.output
    for needle in needles:
        assert needle in res.output, res.output


@pytest.mark.parametrize("text, needle", [
    ('{"x": [1e999, 0.2, 0.3, 0.4, 0.5], "breaks": [0, 0, 0]}', "field 'x[0]' = 1e999 is out of range of a float"),
    ('{"x": [1' + "0" * 400 + ', 0.2, 0.3, 0.4, 0.5], "breaks": [0, 0, 0]}', "field 'x[0]' = 1000"),
    ('{"x": [0.1, 0.2, 0.3, 0.4, 0.5], "breaks": [0, 0, 1' + "0" * 30 + ']}', "field 'breaks[2]'"),
    ('{"x": [0.1, 0.2, 0.3, 0.4, 0.5], "breaks": [0, 0, 0], "id": 1' + "0" * 5000 + '}', "field 'id'"),
    ('{"x": [1e300, 0.2, 0.3, 0.4, 0.5], "breaks": [0, 0, 0]}', "field 'x[0]' = 1e+300 is out of range"),
    ('{"x": [0.1, NaN, 0.3, 0.4, 0.5], "breaks": [0, 0, 0]}', "field 'x[1]' = NaN is not a number"),
    ('{"x": [0.1, 0.2, 0.3, 0.4, -Infinity], "breaks": [0, 0, 0]}', "field 'x[4]' = -Infinity is not a number"),
    ('{"x": [0.1, 0.2, 0.3, 0.4, 0.5], "x": [0, 0, 0, 0, 0], "breaks": [0, 0, 0]}', "field 'x' appears twice"),
    ("[" * 100_000, "not valid JSON (nested too deeply)"),
])
def test_out_of_range_numbers_are_one_line_naming_file_line_and_field(tmp_path, text, needle):
    path = write_lines(tmp_path / "v.jsonl", [json.dumps(GOOD), text])
    res = invoke("measure", path, "-o", tmp_path / "m.jsonl")
    assert_clean(res, 1, f"{path}, line 2: ", needle)
    assert not (tmp_path / "m.jsonl").exists()


def test_huge_and_repeated_weights_are_refused(tmp_path):
    path = write_lines(tmp_path / "v.jsonl", [json.dumps(GOOD)])
    for text, needle in (('{"balance": 1e308}', "'balance' in"), ('{"balance": 1' + "0" * 30 + "}", "out of range"),
                         ('{"balance": 1, "balance": 2}', "'balance' appears twice")):
        (tmp_path / "w.json").write_text(text)
        res = invoke("measure", path, "--weights", tmp_path / "w.json", "-o", tmp_path / "m.jsonl")
        assert_clean(res, 1, "w.json", needle)


def test_a_folder_given_as_a_file_is_reported_as_a_folder(tmp_path):
    (tmp_path / "d.jsonl").mkdir()
    assert_clean(invoke("measure", tmp_path / "d.jsonl", "-o", tmp_path / "m.jsonl"), 1, "is a directory")
    with pytest.raises(InputError, match="is a directory"):
        io.read_json(tmp_path / "d.jsonl")


def test_a_byte_order_mark_is_accepted_in_every_text_input(tmp_path):
    path = tmp_path / "v.jsonl"
    path.write_bytes(b"\xef\xbb\xbf" + json.dumps(GOOD).encode() + b"\n")
    assert len(io.read_genotypes(path)[1]) == 1
    (tmp_path / "w.json").write_bytes(b"\xef\xbb\xbf" + b'{"balance": 1.0}')
    assert io.load_weights(str(tmp_path / "w.json")).get("balance") == 1.0
    from vaserender.data.build import load_spec

    (tmp_path / "job.toml").write_bytes(b"\xef\xbb\xbf" + b"seed = 4\n[[sources]]\nkind = 'random'\ncount = 2\n")
    assert load_spec(tmp_path / "job.toml", {}, base=tmp_path).seed == 4


def test_binary_toml_nan_threshold_small_size_and_mixed_parquet_are_clean(tmp_path):
    (tmp_path / "job.toml").write_bytes(b"\x00\xff\xfe\x80seed")
    assert_clean(invoke("dataset", "build", tmp_path / "job.toml", "-o", tmp_path / "ds"), 1,
                 "job.toml: not a UTF-8 text file")
    path = write_lines(tmp_path / "v.jsonl", [json.dumps(dict(GOOD, extra=1)),
                                              json.dumps(dict(GOOD, x=[3.1, -2.2, 0.3, 1.4, 0.6], extra="a"))])
    assert_clean(invoke("select", path, "--count", 1, "--threshold", "nan", "--weights", "final",
                        "-o", tmp_path / "s.jsonl"), 2, "must be a finite number")
    assert_clean(invoke("select", path, "--count", 2, "--threshold", 0.001, "--weights", "final",
                        "-o", tmp_path / "s.parquet"), 1, "s.parquet: cannot be written as Parquet: field 'extra' holds number and str values")
    assert not (tmp_path / "s.parquet").exists()
    assert_clean(invoke("render", path, "-o", tmp_path / "r", "--size", 8), 1, "--size must be from 16 to 4096")
    assert not (tmp_path / "ds").exists() and not (tmp_path / "r").exists()


def test_verify_reports_a_corrupt_metadata_file(tmp_path):
    from vaserender.data.build import build, load_spec

    root = tmp_path / "ds"
    build(load_spec(None, {"quality": "draft", "size": 32, "sources": [{"kind": "random", "count": 2}]}, base=tmp_path),
          root, base=tmp_path, renderer="farm_doubles:silhouette_renderer", progress=False)
    meta = next(root.glob("*/metadata.parquet"))
    meta.write_bytes(b'PAR1 \xff\xfe not a parquet file')
    res = invoke("dataset", "verify", root)
    assert_clean(res, 1, "problems")
    assert "checksum mismatch" in res.output and "imagefolder" in res.output
