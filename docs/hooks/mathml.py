"""MkDocs hook: typeset the pages' LaTeX as MathML when the site is built, so the browser draws the
equations itself (no script, nothing fetched at view time).

``$$ ... $$`` is a displayed equation, ``$ ... $`` an inline one; text inside ``<pre>``, ``<code>``
and ``<script>``/``<style>`` is left alone, and so is a ``$`` not closed on its line. Applied to the
Markdown pages and to the executed tutorials alike (after their HTML is made).
"""

from __future__ import annotations

import html
import re

from latex2mathml.converter import convert

SKIP = re.compile(r"(<(pre|code|script|style)\b.*?</\2>)", re.S | re.I)
DISPLAY = re.compile(r"\$\$(.+?)\$\$", re.S)
INLINE = re.compile(r"(?<![\\$\w])\$([^$\n]+?)\$(?![\w$])")


def _math(tex: str, display: str) -> str:
    return convert(html.unescape(tex).strip(), display=display)


def typeset(text: str) -> str:
    """``text`` (HTML) with its $-delimited LaTeX turned into MathML outside code and scripts."""
    parts = SKIP.split(text)
    out, skip_next = [], 0
    for i, part in enumerate(parts):
        if skip_next:  # the tag-name group of the split
            skip_next -= 1
            continue
        if SKIP.fullmatch(part or ""):
            out.append(part)
            skip_next = 1
            continue
        part = DISPLAY.sub(lambda m: _math(m.group(1), "block"), part)
        out.append(INLINE.sub(lambda m: _math(m.group(1), "inline"), part))
    return "".join(out)


def on_post_page(output: str, page, config) -> str:
    head, sep, body = output.partition("<body")
    return head + sep + typeset(body) if sep else typeset(output)
