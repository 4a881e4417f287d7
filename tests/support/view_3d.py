"""The designer's 3D view, left undrawn in the browser tests that do not look at it.

Headless Chromium draws WebGL in software, and a viser page draws a frame for every scene
update (and 250 ms of frames after it): a playing preview keeps Chromium's GPU process on more
than a core, and every page load costs it seconds. A test that only reads and moves the
controls needs none of that. viser stops drawing while its canvas's wrapper is out of view (an
IntersectionObserver on the wrapper): a style sheet, in place before the page's own scripts
run, moves the wrapper off the page to its left. The scene, the controls and the messages stay
as they are; the view draws its first frame and no other.

The wrapper is moved, not hidden: with ``display: none`` from the start react-three-fiber never
sizes its canvas and viser's client never starts; hidden only once three.js had marked its
canvas, the wrapper had been seen in view first, and in about one page load in four viser went
on drawing behind it.

viser's element tree is not its API: ``assert_out_of_view`` fails loudly when the style no
longer moves the canvas (a viser upgrade that changed the tree), instead of the tests silently
drawing again. A test that looks at the picture is marked ``view_3d`` (tests/conftest.py) and
sees it drawn.

No app import here: conftest.py loads this in every test process.
"""

from __future__ import annotations

import json

# three.js marks its canvas ``data-engine="three.js r…"``; react-three-fiber puts it in two divs
# of its own (the outer one styled ``touch-action: none`` by viser) inside viser's wrapper.
CANVAS_SELECTOR = "canvas[data-engine^='three.js']"
WRAPPER_SELECTOR = "div:has(> div[style*='touch-action: none'] > div > canvas)"
MOVE_CSS = f"{WRAPPER_SELECTOR} {{ transform: translateX(-300vw) !important; }}"
FLAG = "__trotterMoves3dViewAway"
INIT_SCRIPT = f"""(() => {{
  const sheet = new CSSStyleSheet();
  sheet.replaceSync({json.dumps(MOVE_CSS)});
  document.adoptedStyleSheets = [...document.adoptedStyleSheets, sheet];
  window.{FLAG} = true;
}})();"""


def moves_away(page) -> bool:
    """Whether this page was opened with the 3D view moved out of view."""
    return bool(page.evaluate(f"() => window.{FLAG} === true"))


def assert_out_of_view(page) -> None:
    """The page's three.js canvas is there and wholly left of the page, so viser draws in it
    no more."""
    canvas = page.locator(CANVAS_SELECTOR).first
    canvas.wait_for(state="attached")
    right_px = canvas.evaluate("(canvas) => canvas.getBoundingClientRect().right")
    if right_px > 0:
        raise AssertionError(
            "the designer's 3D view is drawn although this test does not look at it: "
            f"{MOVE_CSS!r} no longer moves viser's canvas wrapper (a viser upgrade?); "
            "fix the selector in tests/support/view_3d.py"
        )
