"""The argument parser of the ``jaxaero`` commands: plain-text help and "did you mean" on usage errors.

* ``--help`` is plain text: the command descriptions are the modules' docstrings, whose reST/Sphinx
  markup (``literal``, :func:`name`, :class:`~pkg.Name`, **bold**) is stripped when the help is printed
  (:func:`plain_text`).
* A misspelt flag (``jaxaero flutter --sensitivites``) is reported by the sub-command it was given to,
  with that sub-command's usage line and the closest option (``did you mean --sensitivities?``), exit
  code 2; a misspelt choice value (``--method pkk``) or command name (``jaxaero fluter``) likewise.
"""

from __future__ import annotations

import argparse
import difflib
import re

__all__ = ["Parser", "plain_text", "suggest"]

_ROLE = re.compile(r":(?:py:)?(?:func|class|mod|meth|attr|data|obj|exc|ref|const|term|doc):`~?([^`]+)`")
_LITERAL = re.compile(r"``([^`]+)``")
_BOLD = re.compile(r"\*\*([^*]+)\*\*")


def plain_text(text: str) -> str:
    """``text`` without reST/Sphinx inline markup: roles become their target's name (the last dotted part
    for ``~`` targets, the written target otherwise), literals and bold their content."""

    def role(m):
        target = m.group(1)
        if m.group(0).split("`", 1)[1].startswith("~"):
            target = target.rsplit(".", 1)[-1]
        return target

    text = _ROLE.sub(role, text)
    text = _LITERAL.sub(r"\1", text)
    text = _BOLD.sub(r"\1", text)
    return text.replace("`", "")


def suggest(word: str, candidates) -> str | None:
    """The candidate closest to ``word`` (difflib ratio ≥ 0.6), or None."""
    hits = difflib.get_close_matches(word, list(candidates), n=1, cutoff=0.6)
    return hits[0] if hits else None


_INVALID_CHOICE = re.compile(r"invalid choice: '([^']*)' \(choose from (.*)\)")


class Parser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` with plain-text help and suggestions (module docstring); sub-parsers
    made by ``add_subparsers().add_parser`` are of this class too."""

    def format_help(self) -> str:
        return plain_text(super().format_help())

    def _option_strings(self):
        return [s for a in self._actions for s in a.option_strings if s.startswith("--")]

    def _subparser(self, namespace):
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):
                name = getattr(namespace, action.dest, None)
                return action.choices.get(name) if name else None
        return None

    def parse_args(self, args=None, namespace=None):
        ns, extras = self.parse_known_args(args, namespace)
        if extras:
            target = self._subparser(ns) or self
            lines = [f"unrecognized arguments: {' '.join(extras)}"]
            for word in extras:
                if word.startswith("-"):
                    hit = suggest(word.split("=", 1)[0], target._option_strings())
                    if hit:
                        lines.append(f"{word}: did you mean {hit}?")
            target.error("; ".join(lines))
        return ns

    def error(self, message):
        m = _INVALID_CHOICE.search(message)
        if m:
            choices = [c.strip().strip("'") for c in m.group(2).split(",")]
            hit = suggest(m.group(1), choices)
            if hit:
                message += f"; did you mean {hit!r}?"
        super().error(message)
