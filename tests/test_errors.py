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
