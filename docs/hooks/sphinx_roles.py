"""MkDocs hook: the docstrings' Sphinx cross-reference roles (``:func:`~pkg.mod.name```, ``:mod:``,
``:class:``, ``:meth:``, ``:data:``, ``:attr:``) shown as code, linked to the object's entry where
the API page documents it, instead of the raw role mkdocstrings leaves in the text.

``~`` shows the last component only, as Sphinx does; a relative name (``.module.name``) is shown
without its leading dots and linked when exactly one documented object's path ends with it.
"""

from __future__ import annotations

import re

ROLE = re.compile(r":(?:func|mod|class|meth|data|attr|obj):<code>(~?)([\w.]+)</code>")
ANCHOR = re.compile(r'\bid="(dragaware(?:\.\w+)*)"')


def link_roles(page_html: str) -> str:
    """``page_html`` with each role replaced by ``<code>`` (in a link to its anchor when the page has one)."""
    anchors = set(ANCHOR.findall(page_html))

    def target(name: str) -> str | None:
        if name in anchors:
            return name
        tail = "." + name.lstrip(".")
        found = [a for a in anchors if a.endswith(tail)]
        return found[0] if len(found) == 1 else None

    def replace(m: re.Match) -> str:
        short, name = m.group(1), m.group(2)
        shown = name.rsplit(".", 1)[-1] if short else name.lstrip(".")
        anchor = target(name)
        code = f"<code>{shown}</code>"
        return f'<a href="#{anchor}">{code}</a>' if anchor else code

    return ROLE.sub(replace, page_html)


def on_page_content(html: str, page, config, files) -> str:
    return link_roles(html)
