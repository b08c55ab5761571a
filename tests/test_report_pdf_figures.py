"""The figures as the PDF renderer gets them (delta_ctrl.report._svg_for_weasyprint): drawn the same.

The independent check is WeasyPrint's own SVG cascade: every element it draws, with the
attributes it draws it with (after inheritance, the stylesheet and ``style``), and the
drawing state its groups set (transform, clip path, opacity), must be the same for the
figure as matplotlib wrote it and for the form the PDF gets.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from typing import Any

import numpy as np
import pytest

pytest.importorskip("weasyprint")

from weasyprint.svg import SVG  # noqa: E402
from weasyprint.svg.defs import get_use_tree  # noqa: E402

from delta_ctrl.plotting import fit_ylim, figure_svg, new_figure, style  # noqa: E402
from delta_ctrl.report import _svg_as_images, _svg_for_weasyprint  # noqa: E402

#: Attributes a group passes to what it draws without inheritance (WeasyPrint's
#: NOT_INHERITED_ATTRIBUTES that change the drawing).
_STATE = ("transform", "clip-path", "opacity", "mask", "filter")


def _figure_svg() -> str:
    """A figure with what the report's figures have: mathtext, a log axis, markers, a legend,
    grid, alpha, a limit line and its annotation, a clipped line."""
    fig, axes = new_figure(2, 1, sharex=False)
    ax, ax_log = axes[:, 0]
    t = np.linspace(0.0, 1.0, 400)
    with style():
        ax.plot(t, np.sin(20 * t), color="C0", label=r"$\tilde q$ (rad)")
        ax.plot(t[::40], np.cos(20 * t[::40]), "o", ms=3, color="C1", alpha=0.6, label=r"$|\ddot x|$ dots")
        fit_ylim(ax, [np.sin(20 * t)], [(0.9, "limit")], symmetric=True)
        ax.set_ylabel("error\n[mm]")
        ax_log.semilogx(np.logspace(-1, 3, 200), np.logspace(-1, 3, 200) ** -0.5, lw=0.8)
        ax_log.set_xlabel(r"$\omega$ [rad/s]")
        ax.legend(loc="upper right")
        fig.suptitle("test figure")
    return figure_svg(fig)


def _drawn(svg: str) -> list[tuple[Any, ...]]:
    """What WeasyPrint draws: per element (groups aside) its tag, cascaded attributes (ids
    aside), text, and the drawing state of its ancestors; ``<use>`` followed to its target."""
    root = ET.fromstring(svg if "xmlns=" in svg[:200] else svg.replace("<svg", '<svg xmlns="http://www.w3.org/2000/svg"', 1))
    doc = SVG(root, "", None)
    out: list[tuple[Any, ...]] = []

    def walk(node: Any, state: tuple[Any, ...]) -> None:
        tag = node.tag
        if tag in ("metadata", "style", "defs"):  # never drawn (the defs are drawn through <use>)
            return
        own = tuple((k, node.get(k)) for k in _STATE if node.get(k) is not None)
        if tag != "g":
            attrs = tuple(sorted((k, v) for k, v in node.attrib.items() if k not in ("id", "style")))
            out.append((tag, attrs, (node.text or "").strip(), state, own))
        if tag == "use":
            tree = get_use_tree(doc, node, 12)
            assert tree is not None
            tree._children = None
            node.cascade(tree)
            walk(tree, state + own)
            return
        for child in node:
            walk(child, state + own)

    walk(doc.tree, ())
    return out


def test_the_pdf_form_of_a_figure_is_drawn_the_same() -> None:
    svg = _figure_svg()
    lean = _svg_for_weasyprint(svg)
    before, after = _drawn(svg), _drawn(lean)
    assert len(before) > 100  # the figure has its elements (not an empty walk)
    assert {t[0] for t in before} >= {"path", "text", "tspan", "use"}
    assert after == before
    # and it is leaner: no style attribute or stylesheet left, fewer elements
    assert not re.search(r"\sstyle=", lean) and "<style" not in lean
    assert len(re.findall(r"<[a-zA-Z]", lean)) < 0.8 * len(re.findall(r"<[a-zA-Z]", svg))


def test_a_group_that_something_refers_to_is_kept() -> None:
    svg = ('<svg xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink" width="10" height="10">'
           '<defs><style type="text/css">*{stroke-linecap: butt}</style><g id="mark"><path d="M 0 0 L 1 1"/></g></defs>'
           '<g id="bare"><use xlink:href="#mark" x="2" y="2" style="stroke: #ff0000"/></g></svg>')
    lean = _svg_for_weasyprint(svg)
    assert 'id="mark"' in lean and 'id="bare"' not in lean
    assert _drawn(lean) == _drawn(svg)


def test_what_is_not_recognised_is_left_as_it_is() -> None:
    other = ('<svg xmlns="http://www.w3.org/2000/svg" width="10" height="10"><defs><style type="text/css">'
             'path {stroke: red}</style></defs><g id="a"><path d="M 0 0 L 1 1" style="stroke-width: 2"/></g></svg>')
    assert _svg_for_weasyprint(other) == other
    important = other.replace("path {stroke: red}", "*{stroke: red}").replace("2\"", "2 !important\"")
    assert _svg_for_weasyprint(important) == important


def test_every_inline_figure_of_a_page_becomes_an_image() -> None:
    svg = _figure_svg()
    page = f"<p>a</p><figure>{svg}</figure><p>b</p><figure>{svg}</figure>"
    out = _svg_as_images(page)
    assert "<svg" not in out and out.count('<img alt="" src="data:image/svg+xml;base64,') == 2
    assert out.startswith("<p>a</p><figure><img") and "</figure><p>b</p>" in out


def _pages_png(pdf: bytes, folder: Any, name: str) -> list[Any]:
    import subprocess

    from PIL import Image

    path = folder / f"{name}.pdf"
    path.write_bytes(pdf)
    subprocess.run(["pdftoppm", "-r", "100", "-png", str(path), str(folder / name)], check=True)
    return [np.asarray(Image.open(p).convert("RGB"), dtype=int) for p in sorted(folder.glob(f"{name}-*.png"))]


def test_figures_drawn_elsewhere_and_placed_give_the_same_pages(tmp_path: Any) -> None:
    """The PDF whose figures were drawn as pages of their own (the second process's part) and
    placed, against the PDF drawn in one piece: the same pages, rasterised at 100 dpi by
    poppler (independent of both), up to anti-aliasing: at most 0.1 % of a page's pixels
    differ, none by more than 96 of 255 levels."""
    import shutil

    from delta_ctrl.report import figure_pages_pdf, render_pdf

    if shutil.which("pdftoppm") is None:
        pytest.skip("poppler's pdftoppm is not installed")
    svg = _figure_svg()
    page = ("<!DOCTYPE html><html><head><style>@page { size: A4; margin: 16mm }"
            "figure img { max-width: 100%; height: auto } figure.half img { max-height: 60mm; width: auto }</style>"
            f"</head><body><h1>Figures</h1><p>text</p><figure class='wide'>{svg}</figure>"
            f"<p>more</p><figure class='half'>{svg}</figure><figure class='wide'>{svg}</figure></body></html>")
    asked: list[list[str]] = []

    def elsewhere(svgs: list[str]) -> Any:
        asked.append(svgs)
        pages = figure_pages_pdf(svgs)
        return lambda: pages

    placed = render_pdf(page, elsewhere)
    whole = render_pdf(page)
    assert len(asked) == 1 and len(asked[0]) == 3
    assert b"/DeltaCtrlFigure2" in placed and b"/DeltaCtrlFigure" not in whole  # the figures were placed
    a, b = _pages_png(whole, tmp_path, "whole"), _pages_png(placed, tmp_path, "placed")
    assert len(a) == len(b) >= 2
    for pa, pb in zip(a, b):
        assert pa.shape == pb.shape
        d = np.abs(pa - pb).max(axis=2)
        assert (d > 0).mean() <= 1e-3 and d.max() <= 96
    # a figure drawn elsewhere that fails: drawn here instead, the same PDF as in one piece
    assert b"/DeltaCtrlFigure" not in render_pdf(page, lambda svgs: (lambda: None))
