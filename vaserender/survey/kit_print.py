"""The print kit: an A4 PDF (instructions, numbered trials, answer sheet) drawn with Pillow.

Pages are drawn at 150 dpi (1240 x 1754 pixels) and saved as a PDF whose pages are
A4 (595 x 842 points). ``answers_template.csv`` is the sheet to type answers into.
"""

from __future__ import annotations

import csv
import html
import re
import textwrap
from pathlib import Path
from typing import Any, Mapping

from vaserender.plots.dataset import load_font
from vaserender.survey import POSITIONS

DPI = 150
PAGE = (1240, 1754)  # A4 at 150 dpi
MARGIN = 90
TRIALS_PER_PAGE = 4
INK, PAPER, FAINT = (30, 30, 36), (255, 255, 255), (170, 174, 186)


def template_texts(texts: str) -> dict[str, str]:
    """Plain text of each ``<template id="text-...">`` of a texts file (markup removed)."""
    out = {}
    for name, body in re.findall(r'<template id="text-([\w-]+)">(.*?)</template>', texts, flags=re.S):
        paragraphs = [re.sub(r"\s+", " ", html.unescape(re.sub(r"<[^>]+>", " ", p))).strip()
                      for p in re.split(r"</p>|<br\s*/?>", body)]
        out[name] = "\n\n".join(p for p in paragraphs if p)
    return out


def _page():
    from PIL import Image, ImageDraw

    img = Image.new("RGB", PAGE, PAPER)
    return img, ImageDraw.Draw(img)


def _paragraphs(draw, text: str, *, y: int, size: int = 28, width: int = 70) -> int:
    font = load_font(size)
    for para in text.split("\n\n"):
        for line in textwrap.wrap(para, width=width):
            draw.text((MARGIN, y), line, fill=INK, font=font)
            y += int(size * 1.45)
        y += size
    return y


def instructions_page(kit: Mapping[str, Any], texts: Mapping[str, str]):
    img, draw = _page()
    draw.text((MARGIN, MARGIN), texts.get("title", "Vase survey"), fill=INK, font=load_font(48))
    y = _paragraphs(draw, texts.get("consent", ""), y=MARGIN + 100)
    y = _paragraphs(draw, texts.get("instructions", ""), y=y + 10)
    how = (f"This booklet has {len(kit['trials'])} numbered trials of four vases, A to D. For each trial, circle "
           f"the letter of the vase you like best on the answer sheet (the last page). Where a trial says "
           f"'attention check', circle the letter it asks for.")
    _paragraphs(draw, how, y=y + 10)
    draw.text((MARGIN, PAGE[1] - MARGIN), f"kit {kit['kit_id']}", fill=FAINT, font=load_font(20))
    return img


def trial_pages(kit: Mapping[str, Any], dataset: Path) -> list:
    from PIL import Image

    by_id = {it["image_id"]: it for it in kit["items"]}
    pages = []
    block = (PAGE[1] - 2 * MARGIN) // TRIALS_PER_PAGE
    cell = (PAGE[0] - 2 * MARGIN) // len(POSITIONS)
    thumb = min(cell - 20, block - 90)
    for start in range(0, len(kit["trials"]), TRIALS_PER_PAGE):
        img, draw = _page()
        for k, trial in enumerate(kit["trials"][start:start + TRIALS_PER_PAGE]):
            y0 = MARGIN + k * block
            title = f"Trial {trial['trial']}"
            if trial["attention"]:
                title += f"   (attention check: please circle {trial['attention']})"
            draw.text((MARGIN, y0), title, fill=INK, font=load_font(30))
            for j, (pos, image_id) in enumerate(zip(POSITIONS, trial["items"])):
                x0 = MARGIN + j * cell
                with Image.open(dataset / by_id[image_id]["file_name"]) as im:
                    im = im.convert("RGBA")
                    f = thumb / max(im.width, im.height)
                    im = im.resize((max(1, round(im.width * f)), max(1, round(im.height * f))), Image.LANCZOS)
                    tile = Image.new("RGBA", (thumb, thumb), PAPER + (255,))
                    tile.alpha_composite(im, ((thumb - im.width) // 2, (thumb - im.height) // 2))
                img.paste(tile.convert("RGB"), (x0 + (cell - thumb) // 2, y0 + 44))
                draw.rectangle((x0 + (cell - thumb) // 2, y0 + 44, x0 + (cell + thumb) // 2, y0 + 44 + thumb), outline=FAINT)
                draw.text((x0 + cell // 2 - 10, y0 + 50 + thumb), pos, fill=INK, font=load_font(32))
        draw.text((MARGIN, PAGE[1] - MARGIN + 20), f"kit {kit['kit_id']}  page {len(pages) + 2}", fill=FAINT, font=load_font(20))
        pages.append(img)
    return pages


def answer_pages(kit: Mapping[str, Any], texts: Mapping[str, str]) -> list:
    pages = []
    rows_per_col, cols = 30, 2
    per_page = rows_per_col * cols
    trials = kit["trials"]
    for start in range(0, len(trials), per_page):
        img, draw = _page()
        draw.text((MARGIN, MARGIN), "Answer sheet", fill=INK, font=load_font(44))
        draw.text((MARGIN, MARGIN + 70), "Participant code: ____________________", fill=INK, font=load_font(28))
        background = texts.get("background", "Any education in art or design?")
        y = _paragraphs(draw, background + "   Yes  /  No", y=MARGIN + 120, size=24, width=85)
        draw.text((MARGIN, y), "Circle one letter per trial.", fill=INK, font=load_font(24))
        top = y + 50
        line = (PAGE[1] - MARGIN - top) // rows_per_col
        for k, trial in enumerate(trials[start:start + per_page]):
            c, r = divmod(k, rows_per_col)
            x = MARGIN + c * (PAGE[0] - 2 * MARGIN) // cols
            yy = top + r * line
            draw.text((x, yy), f"{trial['trial']:>3}", fill=INK, font=load_font(26))
            draw.text((x + 90, yy), "    ".join(POSITIONS), fill=INK, font=load_font(26))
        pages.append(img)
    return pages


def write_print_kit(folder: Path, *, kit: Mapping[str, Any], dataset: Path, texts: str) -> None:
    """Write ``survey.pdf`` and ``answers_template.csv`` into ``folder``."""
    folder.mkdir(parents=True)
    plain = template_texts(texts)
    pages = [instructions_page(kit, plain), *trial_pages(kit, dataset), *answer_pages(kit, plain)]
    pages[0].save(folder / "survey.pdf", format="PDF", save_all=True, append_images=pages[1:], resolution=DPI)
    with open(folder / "answers_template.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["participant", "trial", "choice", "design_education"])
        for t in kit["trials"]:
            w.writerow(["", t["trial"], "", ""])
