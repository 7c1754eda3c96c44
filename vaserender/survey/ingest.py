"""Reading survey responses: the web kit's CSV files and answer sheets typed from paper.

Every row is checked against the kit (``kit.json``): answers of another kit, unknown
ids, a chosen id that is not the item at the chosen position, a trial number outside
the participant's session, a trial answered twice, a participant code with control
characters, a missing field or column are errors that name the file, line and field;
an empty answer on a paper sheet, a web screen skipped because its pictures did not
load, an incomplete session and failed attention checks are warnings, and what they
exclude is counted. A file given twice, or one identical to another, is read once and
reported once. Nothing is dropped without a message.

Formats (header row required; extra columns are kept out of the way):

* web: ``kit_id, participant, trial, item_A, item_B, item_C, item_D, chosen_position,
  chosen_id, response_ms, attention_check, attention_passed`` (+ ``status``,
  ``session_seed``, ``design_education``, ``design``, ``study``, ``session``, ...);
  or the JSON document the web page POSTs to a results endpoint (its ``csv``);
* paper: ``kit_id, participant, trial, choice`` (``choice`` one of A–D, the trial
  numbers of the kit's ``key.csv``; + optional ``design_education``), as in the
  kit's ``print/answers_template.csv``.
"""

from __future__ import annotations

import csv
import hashlib
import json
import unicodedata
from dataclasses import dataclass, field
from io import StringIO
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from vaserender import io
from vaserender.errors import InputError, InvalidRows
from vaserender.survey import POSITIONS
from vaserender.survey.kit import kit_digest

WEB_COLUMNS = ("kit_id", "participant", "trial", "item_A", "item_B", "item_C", "item_D", "chosen_position", "chosen_id",
               "response_ms", "attention_check", "attention_passed")
PAPER_COLUMNS = ("kit_id", "participant", "trial", "choice")
#: Web ``status`` of a screen whose pictures did not load (no answer was accepted).
IMAGES_FAILED = "images_failed"
RESPONSES_FORMAT = "vaserender-survey-responses"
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
    study: str = ""
    session: str = ""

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
    """The kit record (``kit.json``) of a kit folder, checked: its shape, and its kit id
    against its contents (a kit edited after it was made is refused)."""
    path = Path(folder) / "kit.json"
    kit = io.read_json(path)
    if not isinstance(kit, dict) or kit.get("format") != "vaserender-survey-kit" or not isinstance(kit.get("items"), list):
        raise InputError("not a vaserender survey kit (expected format 'vaserender-survey-kit' and an 'items' list)", file=path)
    problem = _kit_problem(kit)
    if problem:
        raise InputError(f"damaged survey kit: {problem}", file=path)
    if kit_digest(kit) != kit["kit_id"]:
        raise InputError(f"its contents do not match its kit id {kit['kit_id']!r}: kit.json was edited after the kit "
                         f"was made (make the kit again with `vaserender survey kit`)", file=path)
    return kit


def _kit_problem(kit: Mapping[str, Any]) -> str:
    """What is wrong with the shape of a kit record, or ""."""
    if not isinstance(kit.get("kit_id"), str) or not kit["kit_id"]:
        return "'kit_id' must be a non-empty string"
    if kit.get("version", 1) not in (1, 2):
        return f"unknown kit format version {kit.get('version')!r} (this vaserender reads versions 1 and 2)"
    if not isinstance(kit.get("parameters"), dict) or not isinstance(kit["parameters"].get("trials"), int):
        return "'parameters' must hold the number of 'trials'"
    if not isinstance(kit.get("dataset"), dict):
        return "'dataset' must be an object"
    if kit.get("version", 1) >= 2 and not isinstance(kit.get("measure_version"), int):
        return "'measure_version' must be an integer"
    ids = set()
    for k, it in enumerate(kit["items"]):
        if not isinstance(it, dict) or not isinstance(it.get("image_id"), str) or not isinstance(it.get("vase_id"), str):
            return f"items[{k}] must be an object with 'image_id' and 'vase_id'"
        if not isinstance(it.get("standardised"), dict):
            return f"items[{k}] lacks its 'standardised' measures"
        ids.add(it["image_id"])
    if len(ids) != len(kit["items"]):
        return "two items share an image id"
    trials = kit.get("trials")
    if not isinstance(trials, list):
        return "'trials' must be a list"
    for k, t in enumerate(trials):
        if (not isinstance(t, dict) or not isinstance(t.get("trial"), int) or not isinstance(t.get("items"), list)
                or len(t["items"]) != len(POSITIONS) or not set(t["items"]) <= ids
                or t.get("attention") not in (None, *POSITIONS)):
            return f"trials[{k}] must have a 'trial' number, {len(POSITIONS)} known 'items' and 'attention' null or A-D"
    return ""


def session_length(kit: Mapping[str, Any]) -> int:
    """Screens of one session (web) or trials of one booklet (paper): scored trials plus attention checks."""
    return len(kit.get("trials", []))


def read_responses(paths: Sequence[Path], *, kit: Mapping[str, Any]) -> Responses:
    """Parse and validate every response file; raises :class:`InputError` listing the problems."""
    known = {it["image_id"] for it in kit["items"]}
    key = {int(t["trial"]): t for t in kit.get("trials", [])}
    out = Responses()
    errors: list[InputError] = []
    seen: dict[tuple[str, int], str] = {}
    screens: dict[tuple[str, str], set[int]] = {}  # (kind, participant) -> trial numbers in the files
    read: dict[Path, Path] = {}
    digests: dict[str, Path] = {}
    for path in paths:
        path = Path(path)
        if path.resolve() in read:
            out.warnings.append(f"{path}: given more than once; read once")
            continue
        read[path.resolve()] = path
        text = _read_text(path)
        digest = hashlib.sha256(text.encode("utf-8")).hexdigest()
        if digest in digests:
            out.warnings.append(f"{path}: identical to {digests[digest]}; skipped (the same answers twice)")
            continue
        digests[digest] = path
        rows, header = _read_csv(path, text=_responses_csv(path, text))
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
                choice = _web_row(row, where, known, kit, out.warnings) if kind == "web" else _paper_row(row, where, key, kit, out.warnings)
            except InputError as err:  # the row helpers know the field; the location is added here
                errors.append(err.at(file=path, line=line))
                continue
            participant, trial = row["participant"], int(row["trial"])
            ident = (participant, trial)
            if ident in seen:
                errors.append(InputError(f"participant {participant!r} trial {trial} repeats {seen[ident]}",
                                         file=path, line=line))
                continue
            seen[ident] = where
            screens.setdefault((kind, participant), set()).add(trial)
            if choice is not None:
                out.choices.append(choice)
    if errors:
        raise InvalidRows("invalid response rows", errors=errors, shown=MAX_ERRORS)
    total = session_length(kit)
    for (kind, participant), trials in sorted(screens.items()):
        if len(trials) < total:
            missing = sorted(set(range(1, total + 1)) - trials)
            out.warnings.append(f"participant {participant!r} ({kind}): incomplete session, {len(trials)} of {total} "
                                f"{'screens' if kind == 'web' else 'trials'} in the files ({len(missing)} missing: "
                                f"{_ranges(missing)})")
    if not out.choices:
        raise InputError(f"the response files ({', '.join(str(Path(p)) for p in paths)}) hold no answered trials")
    return out


def _ranges(numbers: list[int]) -> str:
    """``[1, 2, 3, 7]`` -> ``"1-3, 7"``."""
    parts, start = [], None
    for k, v in enumerate(numbers):
        if start is None:
            start = v
        if k + 1 == len(numbers) or numbers[k + 1] != v + 1:
            parts.append(f"{start}" if start == v else f"{start}-{v}")
            start = None
    return ", ".join(parts)


def _read_text(path: Path) -> str:
    if not path.is_file():
        raise InputError("no such file", file=path)
    try:
        return path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError:
        raise InputError("not a UTF-8 text file", file=path) from None


def _responses_csv(path: Path, text: str) -> str:
    """The CSV text of a response file: the file itself, or the ``csv`` of a web page's JSON document."""
    if path.suffix.lower() != ".json":
        return text
    try:
        doc = json.loads(text)
    except ValueError as err:
        raise InputError(f"not valid JSON ({err})", file=path) from None
    if not isinstance(doc, dict) or doc.get("format") != RESPONSES_FORMAT or not isinstance(doc.get("csv"), str):
        raise InputError(f"not the web survey's results document (expected format {RESPONSES_FORMAT!r} and a 'csv' text)",
                         file=path)
    return doc["csv"]


def _read_csv(path: Path, *, text: str | None = None) -> tuple[list[tuple[int, dict[str, str]]], list[str]]:
    if text is None:
        text = _read_text(path)
    try:
        with StringIO(text, newline="") as f:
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


def _participant(row: Mapping[str, str]) -> str:
    name = _required(row, "participant")
    bad = [ch for ch in name if unicodedata.category(ch) in ("Cc", "Cf")]
    if bad:
        raise InputError(f"holds control characters ({', '.join(sorted({f'U+{ord(ch):04X}' for ch in bad}))}): "
                         f"{name!r}", field="participant")
    return name


def _kit_id(row: Mapping[str, str], kit: Mapping[str, Any]) -> None:
    value = _required(row, "kit_id")
    if value != kit["kit_id"]:
        raise InputError(f"is {value!r} but the kit is {kit['kit_id']!r} (answers of another kit)", field="kit_id")


def _web_row(row, where, known, kit, warnings) -> Choice | None:
    _kit_id(row, kit)
    participant = _participant(row)
    trial = _trial_number(row)
    total = session_length(kit)
    if trial > total:
        raise InputError(f"= {trial} is outside the session (screens 1..{total})", field="trial")
    items = tuple(_required(row, f"item_{p}") for p in POSITIONS)
    for p, item in zip(POSITIONS, items):
        if item not in known:
            raise InputError(f"holds an unknown image id {item!r} (not in the kit)", field=f"item_{p}")
    if len(set(items)) != len(items):
        raise InputError("the four items of a trial must differ")
    if row.get("status", "") == IMAGES_FAILED:
        if row.get("chosen_position", ""):
            raise InputError(f"must be empty on a screen whose pictures did not load (status {IMAGES_FAILED})",
                             field="chosen_position")
        warnings.append(f"{where}: participant {participant!r} screen {trial}: its pictures did not load "
                        f"({row.get('image_errors') or '?'} failed loads); no answer, not scored")
        return None
    if row.get("status", "") not in ("", "answered"):
        raise InputError(f"must be answered or {IMAGES_FAILED}, got {row['status']!r}", field="status")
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
                  source=where, design_education=row.get("design_education", ""), study=row.get("study", ""),
                  session=row.get("session", ""))


def _paper_row(row, where, key, kit, warnings) -> Choice | None:
    _kit_id(row, kit)
    participant = _participant(row)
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
    reasons: dict[str, list[str]] = {}
    for c in responses.choices:
        if c.attention is not None:
            checks[c.participant] = checks.get(c.participant, 0) + 1
            if not c.passed:
                failed[c.participant] = failed.get(c.participant, 0) + 1
                reasons.setdefault(c.participant, []).append(f"trial {c.trial}: asked {c.attention}, chose {POSITIONS[c.chosen]}")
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
        why = "; ".join(f"participant {p!r} failed {failed[p]} of {checks[p]} attention checks ({', '.join(reasons[p])})"
                        for p in excluded)
        raise InputError("no trials left to score after removing attention checks and excluded participants"
                         + (f" (--max-failed {max_failed}): {why}" if why else " (the files hold attention checks only)"))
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
