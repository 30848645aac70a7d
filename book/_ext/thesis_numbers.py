"""Sphinx extension: equations carry the thesis' own numbers.

A display equation labelled ``eq-<chapter>-<n>`` (MyST: ``$$ … $$ (eq-2-15)``) is shown and
referenced as (2.15), the number it has in the thesis, instead of Sphinx's per-page counter.
Other labelled equations keep Sphinx's numbering.
"""

from __future__ import annotations

import re

from docutils import nodes

THESIS_LABEL = re.compile(r"^eq-(\d+)-(\d+[a-z]?)$")


def _renumber(app, doctree) -> None:
    domain = app.env.get_domain("math")
    docname = app.env.docname
    for node in doctree.findall(nodes.math_block):
        label = node.get("label")
        m = THESIS_LABEL.match(label or "")
        if not m:
            continue
        number = f"{m.group(1)}.{m.group(2)}"
        node["number"] = number
        domain.equations[label] = (docname, number)


def setup(app):
    app.connect("doctree-read", _renumber)
    return {"version": "1.0", "parallel_read_safe": False, "parallel_write_safe": True}
