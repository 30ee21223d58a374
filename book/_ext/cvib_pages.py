"""Sphinx fixes for a clean browser console on every page, loaded as a local extension.

- Each page carried sphinx-thebe's inline configuration script twice (its set-up runs once
  per reading pass), so the browser stopped at ``const THEBE_JS_URL`` declared a second
  time ("Identifier 'THEBE_JS_URL' has already been declared"). A script is now written
  once per page: later copies of the same file or the same inline body are dropped.
- The theme's first inline script sets the colour mode to the reader's stored choice or to
  the page context's ``default_mode``, which Jupyter Book leaves empty, so the theme logged
  "Got invalid theme mode" on a first visit. It is "light" (the figures are drawn on white)
  unless ``html_context`` sets it.

The handler runs early (priority 100): Sphinx stops calling ``html-page-context`` handlers at
the first one that returns a template name.

``tests/test_browser.py`` checks that no page logs a console error.
"""

from __future__ import annotations


def _clean_page(app, pagename, templatename, context, doctree):
    if not context.get("default_mode"):
        context["default_mode"] = "light"
    scripts = context.get("script_files")
    if not scripts:
        return
    seen, kept = set(), []
    for script in scripts:
        filename = getattr(script, "filename", script) or ""  # a str in older Sphinx
        key = (filename, getattr(script, "attributes", {}).get("body", ""))
        if key in seen:
            continue
        seen.add(key)
        kept.append(script)
    scripts[:] = kept


def setup(app):
    app.connect("html-page-context", _clean_page, priority=100)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
