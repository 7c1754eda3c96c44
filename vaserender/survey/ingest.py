"""Reading survey responses: the web kit's CSV files and answer sheets typed from paper.

Every row is checked against the kit (``kit.json``): unknown ids, a chosen id that
is not the item at the chosen position, a trial answered twice, a missing field or
column are errors that name the file, line and field; an empty answer on a paper
sheet and failed attention checks are warnings, and what they exclude is counted.
Nothing is dropped without a message.

Formats (header row required; extra columns are kept out of the way):

* web: ``participant, trial, item_A, item_B, item_C, item_D, chosen_position,
  chosen_id, response_ms, attention_check, attention_passed`` (+ ``kit_id``,
  ``session_seed``, ``design_education``, ``design``);
* paper: ``participant, trial, choice`` (``choice`` one of A–D, the trial numbers
  of the kit's ``key.csv``; + optional ``design_education``).
"""

from __future__ import annotations

import csv
import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from vaserender.errors import InputError, InvalidRows
from vaserender.survey import POSITIONS

WEB_COLUMNS = ("participant", "trial", "item_A", "item_B", "item_C", "item_D", "chosen_position", "chosen_id",
               "response_ms", "attention_check", "attention_passed")
PAPER_COLUMNS = ("participant", "trial", "choice")
MAX_ERRORS = 20


@dataclass(frozen=True, kw_only=True)
class Choice:
    """One answered trial."""

    participant: str
    trial: int
    items: tuple[str, ...]
    chosen: int  # slot 0..3 (position A..D)
    response_ms: float | None
    attention: str | None  # the instructed position of an attention check, else None
    source: str  # "file, line 3"
    design_education: str = ""

    @property
    def passed(self) -> bool | None:
        return None if self.attention is None else POSITIONS[self.chosen] == self.attention


@dataclass(frozen=True, kw_only=True)
class Responses:
    """What the response files hold: the answered trials, the warnings, and each file read."""

    choices: list[Choice] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    files: list[dict[str, Any]] = field(default_factory=list)


def read_kit(folder: Path) -> dict[str, Any]:
    """The kit record (``kit.json``) of a kit folder."""
    from vaserender import io

    path = Path(folder) / "kit.json"
    kit = io.read_json(path)
    if not isinstance(kit, dict) or kit.get("format") != "vaserender-survey-kit" or not isinstance(kit.get("items"), list):
        raise InputError("not a vaserender survey kit (expected format 'vaserender-survey-kit' and an 'items' list)", file=path)
    return kit


def read_responses(paths: Sequence[Path], *, kit: Mapping[str, Any]) -> Responses:
    """Parse and validate every response file; raises :class:`InputError` listing the problems."""
    known = {it["image_id"] for it in kit["items"]}
    key = {int(t["trial"]): t for t in kit.get("trials", [])}
    out = Responses()
    errors: list[InputError] = []
    seen: dict[tuple[str, int], str] = {}
    for path in paths:
        path = Path(path)
        rows, header = _read_csv(path)
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        if set(WEB_COLUMNS) <= set(header):
            kind = "web"
        elif set(PAPER_COLUMNS) <= set(header):
            kind = "paper"
        else:
            have = set(header)
            web_missing = [c for c in WEB_COLUMNS if c not in have]
            paper_missing = [c for c in PAPER_COLUMNS if c not in have]
            raise InputError(f"missing columns: as a web file {', '.join(web_missing)}; "
                             f"as a paper answer sheet {', '.join(paper_missing)}", file=path, line=1)
        out.files.append({"path": str(path), "kind": kind, "rows": len(rows), "sha256": digest})
        for line, row in rows:
            where = f"{path}, line {line}"
            try:
                choice = _web_row(row, where, known, kit) if kind == "web" else _paper_row(row, where, key, out.warnings)
            except InputError as err:  # the row helpers know the field; the location is added here
                errors.append(err.at(file=path, line=line))
                continue
            if choice is None:
                continue
            ident = (choice.participant, choice.trial)
            if ident in seen:
                errors.append(InputError(f"participant {choice.participant!r} trial {choice.trial} repeats {seen[ident]}",
                                         file=path, line=line))
                continue
            seen[ident] = where
            out.choices.append(choice)
    if errors:
        raise InvalidRows("invalid response rows", errors=errors, shown=MAX_ERRORS)
    if not out.choices:
        raise InputError("the response files hold no answered trials")
    return out


def _read_csv(path: Path) -> tuple[list[tuple[int, dict[str, str]]], list[str]]:
    if not path.is_file():
        raise InputError("no such file", file=path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            reader = csv.reader(f)
            try:
                header = [h.strip() for h in next(reader)]
            except StopIteration:
                raise InputError("empty file (expected a header row)", file=path) from None
            dupes = sorted({h for h in header if header.count(h) > 1})
            if dupes:
                raise InputError(f"repeated columns: {', '.join(dupes)}", file=path, line=1)
            rows = []
            for values in reader:
                if not any(v.strip() for v in values):
                    continue
                line = reader.line_num
                if len(values) > len(header):
                    raise InputError(f"{len(values)} fields but the header has {len(header)}", file=path, line=line)
                values = values + [""] * (len(header) - len(values))
                rows.append((line, {h: v.strip() for h, v in zip(header, values)}))
    except UnicodeDecodeError:
        raise InputError("not a UTF-8 text file", file=path) from None
    except csv.Error as err:
        raise InputError(f"not a readable CSV file ({err})", file=path) from None
    return rows, header


def _required(row: Mapping[str, str], name: str) -> str:
    value = row.get(name, "")
    if value == "":
        raise InputError("is empty", field=name)
    return value


def _trial_number(row: Mapping[str, str]) -> int:
    text = _required(row, "trial")
    try:
        value = int(text)
    except ValueError:
        raise InputError(f"must be a whole number, got {text!r}", field="trial") from None
    if value < 1:
        raise InputError(f"must be 1 or more, got {value}", field="trial")
    return value


def _position(text: str, name: str) -> int:
    letter = text.upper()
    if letter not in POSITIONS:
        raise InputError(f"must be one of {', '.join(POSITIONS)}, got {text!r}", field=name)
    return POSITIONS.index(letter)


def _web_row(row, where, known, kit) -> Choice:
    participant = _required(row, "participant")
    trial = _trial_number(row)
    if row.get("kit_id") and kit.get("kit_id") and row["kit_id"] != kit["kit_id"]:
        raise InputError(f"is {row['kit_id']!r} but the kit is {kit['kit_id']!r} (responses of another kit?)", field="kit_id")
    items = tuple(_required(row, f"item_{p}") for p in POSITIONS)
    for p, item in zip(POSITIONS, items):
        if item not in known:
            raise InputError(f"holds an unknown image id {item!r} (not in the kit)", field=f"item_{p}")
    if len(set(items)) != len(items):
        raise InputError("the four items of a trial must differ")
    slot = _position(_required(row, "chosen_position"), "chosen_position")
    chosen_id = _required(row, "chosen_id")
    if chosen_id != items[slot]:
        raise InputError(f"{chosen_id!r} is not the item at position {POSITIONS[slot]} ({items[slot]!r})", field="chosen_id")
    text = _required(row, "response_ms")
    try:
        ms = float(text)
    except ValueError:
        raise InputError(f"must be a number, got {text!r}", field="response_ms") from None
    if not np.isfinite(ms) or ms < 0:
        raise InputError(f"must be a non-negative number, got {text!r}", field="response_ms")
    attention = row.get("attention_check", "").upper() or None
    if attention is not None and attention not in POSITIONS:
        raise InputError(f"must be empty or one of {', '.join(POSITIONS)}, got {attention!r}", field="attention_check")
    recorded = row.get("attention_passed", "").lower()
    if attention is not None and recorded not in ("", "true", "false", "1", "0", "pass", "fail"):
        raise InputError(f"must be true or false, got {recorded!r}", field="attention_passed")
    return Choice(participant=participant, trial=trial, items=items, chosen=slot, response_ms=ms, attention=attention,
                  source=where, design_education=row.get("design_education", ""))


def _paper_row(row, where, key, warnings) -> Choice | None:
    participant = _required(row, "participant")
    trial = _trial_number(row)
    if trial not in key:
        raise InputError(f"= {trial} is not in the kit's key (trials 1..{max(key) if key else 0})", field="trial")
    text = row.get("choice", "")
    if text == "":
        warnings.append(f"{where}: participant {participant!r} left trial {trial} unanswered; not scored")
        return None
    slot = _position(text, "choice")
    entry = key[trial]
    return Choice(participant=participant, trial=trial, items=tuple(entry["items"]), chosen=slot, response_ms=None,
                  attention=entry.get("attention") or None, source=where, design_education=row.get("design_education", ""))


def screen_attention(responses: Responses, *, max_failed: int) -> tuple[list[Choice], dict[str, Any]]:
    """The scored trials: attention checks removed, and participants who failed more than
    ``max_failed`` checks excluded (each named in a warning)."""
    failed: dict[str, int] = {}
    checks: dict[str, int] = {}
    for c in responses.choices:
        if c.attention is not None:
            checks[c.participant] = checks.get(c.participant, 0) + 1
            if not c.passed:
                failed[c.participant] = failed.get(c.participant, 0) + 1
                responses.warnings.append(f"{c.source}: participant {c.participant!r} failed the attention check of "
                                          f"trial {c.trial} (asked {c.attention}, chose {POSITIONS[c.chosen]})")
    excluded = sorted(p for p, n in failed.items() if n > max_failed)
    kept = [c for c in responses.choices if c.attention is None and c.participant not in excluded]
    for p in excluded:
        n = sum(1 for c in responses.choices if c.participant == p and c.attention is None)
        responses.warnings.append(f"participant {p!r} failed {failed[p]} of {checks[p]} attention checks "
                                  f"(more than --max-failed {max_failed}): their {n} trials are excluded")
    participants = sorted({c.participant for c in responses.choices})
    stats = {
        "participants": len(participants),
        "participants_excluded": excluded,
        "answered_trials": len(responses.choices),
        "attention_checks": sum(checks.values()),
        "attention_failed": sum(failed.values()),
        "scored_trials": len(kept),
    }
    if not kept:
        raise InputError("no trials left to score after removing attention checks and excluded participants")
    return kept, stats


def read_truth(path: Path) -> tuple[list[str], np.ndarray]:
    """A CSV of ``item_id, score`` (header ``item_id`` or ``image_id``, and ``score`` or
    ``true_score``): the known scores a simulated participant chooses by."""
    path = Path(path)
    rows, header = _read_csv(path)
    id_col = next((c for c in ("item_id", "image_id", "id") if c in header), None)
    score_col = next((c for c in ("true_score", "score") if c in header), None)
    if id_col is None or score_col is None:
        raise InputError(f"needs columns item_id and score (or true_score); found {', '.join(header)}", file=path, line=1)
    ids, scores, seen = [], [], {}
    for line, row in rows:
        item = row[id_col]
        if item == "":
            raise InputError("is empty", file=path, line=line, field=id_col)
        if item in seen:
            raise InputError(f"{item!r} repeats line {seen[item]}", file=path, line=line, field=id_col)
        seen[item] = line
        try:
            value = float(row[score_col])
        except ValueError:
            raise InputError(f"must be a number, got {row[score_col]!r}", file=path, line=line, field=score_col) from None
        if not np.isfinite(value):
            raise InputError(f"must be finite, got {row[score_col]!r}", file=path, line=line, field=score_col)
        ids.append(item)
        scores.append(value)
    if len(ids) < 4:
        raise InputError(f"a simulation needs at least 4 items, found {len(ids)}", file=path)
    return ids, np.array(scores)
