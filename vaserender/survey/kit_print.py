"""The print kit: an A4 vector PDF (reportlab) and the answer template to type the sheets into.

``survey.pdf``: the instructions (the ``paper-*`` texts), the numbered trials four to a
page, each vase embedded at the dataset's own resolution, and the answer sheet. Every
page carries the kit id and "page n of N" as text, so a page that strays from its
booklet is recognised. ``answers_template.csv`` has a ``kit_id`` column, filled in,
that ``survey ingest`` checks against the kit.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any, Mapping

from reportlab.lib.pagesizes import A4
from reportlab.lib.utils import simpleSplit
from reportlab.pdfbase import pdfmetrics
from reportlab.pdfbase.ttfonts import TTFont
from reportlab.pdfgen.canvas import Canvas

from vaserender.survey import POSITIONS
from vaserender.survey.texts import plain, substitute

PAGE_W, PAGE_H = A4  # points (1/72 inch)
MARGIN = 40.0
TRIALS_PER_PAGE = 4
IMAGE = 124.0  # printed size of one vase, points
SHEET_COLUMNS, SHEET_ROWS = 3, 25
FONT, BOLD = "Vera", "VeraBd"  # Bitstream Vera, shipped with reportlab: the text layer is Unicode
INK, FAINT = (0.12, 0.12, 0.14), (0.55, 0.57, 0.62)
ANSWER_COLUMNS = ("kit_id", "participant", "trial", "choice", "design_education")


def print_dpi(image_px: int) -> float:
    """The resolution (dots per inch) at which an ``image_px``-pixel-wide picture prints in the booklet."""
    return image_px / (IMAGE / 72.0)


def _fonts() -> None:
    for name, file in ((FONT, "Vera.ttf"), (BOLD, "VeraBd.ttf")):
        if name not in pdfmetrics.getRegisteredFontNames():
            pdfmetrics.registerFont(TTFont(name, file))


def _lines(text: str, *, size: float, width: float) -> list[str]:
    """``text`` (paragraphs separated by blank lines) wrapped to ``width`` points; "" between paragraphs."""
    out: list[str] = []
    for para in text.split("\n\n"):
        out.extend(simpleSplit(para, FONT, size, width))
        out.append("")
    return out


class Booklet:
    """A canvas that numbers its pages: ``page n of N`` and the kit id on every one."""

    def __init__(self, path: Path, *, kit_id: str, pages: int, texts: Mapping[str, str], title: str) -> None:
        self.canvas = Canvas(str(path), pagesize=A4, pageCompression=1, invariant=1)
        self.canvas.setTitle(title)
        self.canvas.setSubject(f"vaserender survey kit {kit_id}")
        self.kit_id, self.pages, self.texts, self.title = kit_id, pages, texts, title
        self.page = 0

    def new_page(self) -> float:
        """Start a page (header and footer drawn); returns the y of the first text line."""
        if self.page:
            self.canvas.showPage()
        self.page += 1
        c = self.canvas
        c.setFillColorRGB(*FAINT)
        c.setFont(FONT, 8.5)
        c.drawString(MARGIN, PAGE_H - MARGIN + 14, self.title)
        c.drawRightString(PAGE_W - MARGIN, PAGE_H - MARGIN + 14, f"kit {self.kit_id}")
        footer = substitute(plain(self.texts["paper-footer"]), {"kit": self.kit_id, "page": self.page, "pages": self.pages})
        c.drawCentredString(PAGE_W / 2, MARGIN - 20, footer)
        c.setFillColorRGB(*INK)
        return PAGE_H - MARGIN - 10

    def text(self, lines: list[str], *, y: float, size: float, font: str = FONT, x: float = MARGIN) -> float:
        c = self.canvas
        c.setFont(font, size)
        for line in lines:
            if line:
                c.drawString(x, y, line)
            y -= size * (1.45 if line else 0.7)
        return y

    def save(self) -> None:
        self.canvas.save()


def instruction_lines(texts: Mapping[str, str]) -> list[tuple[str, float, str]]:
    """The instruction pages' lines as ``(text, size, font)``."""
    width = PAGE_W - 2 * MARGIN
    out = [(line, 11.0, FONT) for part in ("paper-consent", "paper-instructions")
           for line in _lines(plain(texts[part]), size=11, width=width)]
    return [(plain(texts["text-title"]), 20.0, BOLD), ("", 20.0, FONT), *out]


def _instruction_pages(lines: list[tuple[str, float, str]]) -> list[list[tuple[str, float, str]]]:
    pages, page, y = [], [], PAGE_H - MARGIN - 10
    for line, size, font in lines:
        step = size * (1.45 if line else 0.7)
        if y - step < MARGIN + 10 and page:
            pages.append(page)
            page, y = [], PAGE_H - MARGIN - 10
        page.append((line, size, font))
        y -= step
    return pages + [page]


def write_print_kit(folder: Path, *, kit: Mapping[str, Any], dataset: Path, texts: Mapping[str, str]) -> None:
    """Write ``survey.pdf`` and ``answers_template.csv`` into ``folder``; ``texts`` the filled templates."""
    _fonts()
    folder.mkdir(parents=True)
    trials = kit["trials"]
    intro = _instruction_pages(instruction_lines(texts))
    per_sheet = SHEET_COLUMNS * SHEET_ROWS
    n_pages = len(intro) + math.ceil(len(trials) / TRIALS_PER_PAGE) + math.ceil(len(trials) / per_sheet)
    book = Booklet(folder / "survey.pdf", kit_id=kit["kit_id"], pages=n_pages, texts=texts,
                   title=plain(texts["text-title"]))
    for page in intro:
        y = book.new_page()
        for line, size, font in page:
            y = book.text([line], y=y, size=size, font=font)
    files = {it["image_id"]: str(Path(dataset) / it["file_name"]) for it in kit["items"]}
    for start in range(0, len(trials), TRIALS_PER_PAGE):
        trial_page(book, trials[start:start + TRIALS_PER_PAGE], files=files)
    for start in range(0, len(trials), per_sheet):
        answer_sheet(book, trials[start:start + per_sheet])
    book.save()
    with open(folder / "answers_template.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(ANSWER_COLUMNS)
        for t in trials:
            w.writerow([kit["kit_id"], "", t["trial"], "", ""])


def trial_page(book: Booklet, trials: list[Mapping[str, Any]], *, files: Mapping[str, str]) -> None:
    """Up to four trials, each a heading and its four vases A-D across the page."""
    c = book.canvas
    top = book.new_page()
    block = (top - MARGIN) / TRIALS_PER_PAGE
    cell = (PAGE_W - 2 * MARGIN) / len(POSITIONS)
    for k, trial in enumerate(trials):
        y = top - k * block
        c.setFont(BOLD, 12)
        c.drawString(MARGIN, y - 12, substitute(plain(book.texts["paper-trial"]), {"n": trial["trial"]}))
        if trial["attention"]:
            c.setFont(FONT, 11)
            c.drawString(MARGIN + 80, y - 12, substitute(plain(book.texts["paper-check"]), {"position": trial["attention"]}))
        for j, (pos, image_id) in enumerate(zip(POSITIONS, trial["items"])):
            x = MARGIN + j * cell + (cell - IMAGE) / 2
            c.drawImage(files[image_id], x, y - 20 - IMAGE, width=IMAGE, height=IMAGE, preserveAspectRatio=True,
                        mask="auto")
            c.setStrokeColorRGB(*FAINT)
            c.rect(x, y - 20 - IMAGE, IMAGE, IMAGE, stroke=1, fill=0)
            c.setFont(BOLD, 13)
            c.drawCentredString(x + IMAGE / 2, y - 20 - IMAGE - 16, pos)


def answer_sheet(book: Booklet, trials: list[Mapping[str, Any]]) -> None:
    """The sheet: kit id, participant code, the background question, one row of A B C D per trial."""
    c, texts = book.canvas, book.texts
    y = book.new_page()
    c.setFont(BOLD, 18)
    c.drawString(MARGIN, y - 14, plain(texts["paper-sheet-title"]))
    c.drawRightString(PAGE_W - MARGIN, y - 14, f"kit {book.kit_id}")
    y -= 40
    c.setFont(FONT, 11)
    c.drawString(MARGIN, y, plain(texts["paper-code"]) + ":")
    c.rect(MARGIN + 250, y - 6, 180, 20)
    y -= 30
    width = PAGE_W - 2 * MARGIN
    y = book.text(simpleSplit(plain(texts["text-background"]), FONT, 11, width), y=y, size=11)
    answers = "      ".join(plain(texts[k]) for k in ("text-answer-yes", "text-answer-no", "text-answer-unsaid"))
    y = book.text([answers], y=y, size=11, x=MARGIN + 20)
    y = book.text(simpleSplit(plain(texts["paper-sheet"]), FONT, 10, width), y=y - 6, size=10)
    row = (y - MARGIN - 6) / SHEET_ROWS
    col = width / SHEET_COLUMNS
    for k, trial in enumerate(trials):
        cx, r = divmod(k, SHEET_ROWS)
        x, yy = MARGIN + cx * col, y - (r + 0.8) * row
        c.setFont(BOLD, 11)
        c.drawRightString(x + 28, yy, str(trial["trial"]))
        c.setFont(FONT, 12)
        for j, pos in enumerate(POSITIONS):
            px = x + 48 + j * 30
            c.setStrokeColorRGB(*FAINT)
            c.circle(px, yy + 4, 9, stroke=1, fill=0)
            c.drawCentredString(px, yy, pos)
