"""Fuzzed genotype files (JSONL, and CSV or binary where JSONL is expected) and survey answer
files (CSV): every command that reads one either succeeds or fails cleanly: exit 1 or 2, one message naming the file, no
traceback, and no partial output."""

from __future__ import annotations

import csv
import io as io_module
import json
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings, strategies as st

from survey_helpers import WEB_HEADER, build_dataset
from vaserender import io
from vaserender.cli import main
from vaserender.errors import InputError

GOOD = {"x": [0.1, 0.2, 0.3, 0.4, 0.5], "breaks": [0, 0, 0]}

numbers = st.one_of(
    st.integers(), st.integers(min_value=-(10**400), max_value=10**400),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0, 2, 18, 33, 34, 49, 1e300, -1e7, 2**63]),
)
ids = st.one_of(st.text(max_size=20), st.sampled_from(["../x", "/abs", "a\0b", "x" * 300, "Vase", "vase", "ok-1"]))
scalars = st.one_of(st.none(), st.booleans(), numbers, st.text(max_size=10))
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=6) | st.dictionaries(st.text(max_size=5), inner,
                                                                                             max_size=4), max_leaves=12)


@st.composite
def records(draw) -> str:
    """A JSON line near a genotype: good fields broken one way or another."""
    rec = dict(GOOD)
    if draw(st.booleans()):
        rec["x"] = draw(st.one_of(st.lists(numbers, min_size=0, max_size=7), values))
    if draw(st.booleans()):
        rec["breaks"] = draw(st.one_of(st.lists(numbers, min_size=0, max_size=4), values))
    if draw(st.booleans()):
        rec["id"] = draw(st.one_of(ids, values))
    for key in draw(st.lists(st.sampled_from(["x", "breaks", "extra"]), max_size=2)):
        rec.pop(key, None) if key != "extra" else rec.setdefault("extra", draw(values))
    return json.dumps(rec, allow_nan=True)


lines = st.one_of(
    records(),
    st.builds(json.dumps, values),
    st.text(max_size=40),  # anything, CSV rows included
    st.builds(lambda row: ",".join(map(str, row)), st.lists(numbers, max_size=8)),
)
files = st.one_of(
    st.lists(lines, max_size=5).map(lambda ls: "\n".join(ls).encode("utf-8", "surrogatepass")),
    st.binary(max_size=80),
    st.lists(lines, min_size=1, max_size=3).map(lambda ls: b"\xef\xbb\xbf" + "\n".join(ls).encode("utf-8", "surrogatepass")),
)


def check_clean(result, path: Path, output: Path) -> None:
    assert "Traceback" not in result.output and "This is a bug" not in result.output, result.output
    assert result.exit_code in (0, 1, 2), result.output
    if result.exit_code:
        assert str(path) in result.output, result.output
        assert not output.exists()


FUZZ = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@FUZZ
@given(content=files, suffix=st.sampled_from([".jsonl", ".csv"]))
def test_measure_reads_any_file_cleanly(tmp_path, content, suffix):
    path, output = tmp_path / f"vases{suffix}", tmp_path / "out" / "m.jsonl"
    path.write_bytes(content)
    if output.exists():
        output.unlink()
    check_clean(CliRunner().invoke(main, ["measure", str(path), "-o", str(output)]), path, output)


@FUZZ
@given(content=files)
def test_dataset_build_refuses_any_bad_genotype_file_before_writing(tmp_path, content):
    path, output = tmp_path / "vases.jsonl", tmp_path / "ds"
    path.write_bytes(content)
    try:
        io.read_genotypes(path, file_names=True)
        return  # a valid file would be rendered: the farm's own tests cover that
    except InputError:
        pass
    result = CliRunner().invoke(main, ["dataset", "build", "--genotypes", str(path), "--quality", "draft",
                                       "--size", "32", "-o", str(output)])
    assert result.exit_code == 1
    check_clean(result, path, output)



# ----------------------------------------------------------------- survey answers (CSV)


@pytest.fixture(scope="module")
def kit(tmp_path_factory) -> tuple[Path, dict]:
    tmp = tmp_path_factory.mktemp("kit")
    build_dataset(tmp, count=4)
    assert CliRunner().invoke(main, ["survey", "kit", str(tmp / "ds"), "--trials", "6", "-o", str(tmp / "kit")]).exit_code == 0
    return tmp / "kit", json.loads((tmp / "kit" / "kit.json").read_text())


cells = st.one_of(st.text(max_size=12), st.sampled_from(["", "A", "E", "nan", "inf", "-1", "1" + "0" * 40, "1e400",
                                                         "true", "P\0", "../p", '"', "a,b"]),
                  numbers.map(str))


@st.composite
def answer_files(draw, kit: dict) -> bytes:
    """A web answers CSV near a valid one: real rows with some cells, columns or bytes broken."""
    ids = [it["image_id"] for it in kit["items"]]
    header = list(WEB_HEADER)
    if draw(st.booleans()):
        header = draw(st.permutations(header)) if draw(st.booleans()) else header[:draw(st.integers(0, len(header)))]
    rows = []
    for trial in range(1, draw(st.integers(0, 4)) + 1):
        shown = draw(st.permutations(ids))[:4]
        good = {"participant": "P1", "kit_id": kit["kit_id"], "session_seed": "7", "design": "adaptive",
                "design_education": "no", "trial": str(trial), "item_A": shown[0], "item_B": shown[1],
                "item_C": shown[2], "item_D": shown[3], "chosen_position": "A", "chosen_id": shown[0],
                "response_ms": "900", "attention_check": "", "attention_passed": ""}
        row = [good.get(column, "") for column in header]
        for _ in range(draw(st.integers(0, 2))):
            if row:
                row[draw(st.integers(0, len(row) - 1))] = draw(cells)
        rows.append(row)
    buffer = io_module.StringIO()
    csv.writer(buffer).writerows([header, *rows])
    text = buffer.getvalue().encode("utf-8", "surrogatepass")
    return draw(st.sampled_from([text, b"\xef\xbb\xbf" + text, text[:len(text) // 2], text.replace(b",", b";")]))


@FUZZ
@given(data=st.data())
def test_survey_ingest_reads_any_answers_file_cleanly(kit, tmp_path, data):
    folder, record = kit
    content = data.draw(st.one_of(answer_files(record), st.binary(max_size=80)))
    path, output = tmp_path / "answers.csv", tmp_path / "results"
    path.write_bytes(content)
    shutil.rmtree(output, ignore_errors=True)
    result = CliRunner().invoke(main, ["survey", "ingest", str(path), "--kit", str(folder), "-o", str(output)])
    check_clean(result, path, output)
