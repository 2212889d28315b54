"""MkDocs hook: render the docstrings' Sphinx roles.

The package's docstrings cross-reference with Sphinx roles (:func:`name`, :class:`~pkg.Name`, …), which
mkdocstrings does not interpret: rendered as Markdown they read ``:func:<code>name</code>``.  This hook
turns every role in a page's HTML into inline code of its target (the last dotted part for a ``~`` target,
as Sphinx shows it), in text and in code blocks alike; tests/test_outputs.py greps the built site for raw
roles.
"""

from __future__ import annotations

import re

ROLES = r"(?:py:)?(?:func|class|mod|meth|attr|data|obj|exc|const|ref|term|doc)"
# the role before a Markdown code span: ":func:<code>~a.b</code>"
_HTML = re.compile(rf":{ROLES}:<code>(~?)([^<]*)</code>")
# a role left as written (inside code blocks): ":func:`~a.b`"
_RAW = re.compile(rf":{ROLES}:`(~?)([^`]*)`")
# a role whose backticks were eaten by neighbouring code spans: ":mod:identification"
_BARE = re.compile(rf":{ROLES}:(?=[A-Za-z_<])")


def _target(tilde: str, target: str) -> str:
    return target.rsplit(".", 1)[-1] if tilde else target


def render_roles(html: str) -> str:
    """``html`` with Sphinx roles turned into inline code of their targets."""
    html = _HTML.sub(lambda m: f"<code>{_target(m.group(1), m.group(2))}</code>", html)
    html = _RAW.sub(lambda m: _target(m.group(1), m.group(2)), html)
    return _BARE.sub("", html)


def on_page_content(html, page, config, files):  # noqa: ARG001 - the MkDocs hook signature
    return render_roles(html)


def on_post_page(output, page, config):  # noqa: ARG001 - the whole page: its navigation and table of contents too
    return render_roles(output)
