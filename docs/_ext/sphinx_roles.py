"""Griffe extension for the API reference (mkdocs.yml): terl's docstrings are written
with Sphinx's roles and literal blocks; this turns them into Markdown when the docs are
built, without touching the source.

* ``:func:`name```, ``:class:``, ``:meth:``, ``:mod:``, ``:data:``, ``:attr:`` become a
  cross-reference to the object's entry in the API reference when the name resolves to
  a public object of a public module (every public module has a page), else inline code.
  ``~a.b.c`` shows ``c``.
* A paragraph ending in ``::`` introduces an indented literal block: it becomes one
  ``:``, and the block a fenced Python/text block.
* A simple reStructuredText table (rows of ``=`` underlines) becomes a fenced text block.
"""

from __future__ import annotations

import re

import griffe

ROLE = re.compile(r":(?:py:)?(func|class|meth|mod|data|attr|obj|exc):`(~?)([^`]+)`")
RST_RULE = re.compile(r"^\s*=+(\s+=+)+\s*$")


def _public(path: str) -> bool:
    return all(not part.startswith("_") for part in path.split("."))


class SphinxRoles(griffe.Extension):
    """Rewrites every docstring of the loaded package once, after it is loaded."""

    def on_package(self, *, pkg: griffe.Module, **kwargs) -> None:
        self.pkg = pkg
        self._walk(pkg)

    def _walk(self, obj) -> None:
        if obj.docstring is not None:
            obj.docstring.value = self._rewrite(obj, obj.docstring.value)
        for member in obj.members.values():
            if not member.is_alias:
                self._walk(member)

    def _target(self, obj, name: str) -> str | None:
        scope = obj if obj.is_module or obj.is_class else obj.parent
        candidates = [name]
        try:
            candidates.insert(0, scope.resolve(name))
        except Exception:
            pass
        if not name.startswith("terl"):
            candidates.append(f"{scope.module.path}.{name}")
        for path in candidates:
            try:
                target = self.pkg.modules_collection.get_member(path)
                if target.is_alias:
                    target = target.final_target
            except Exception:
                continue
            if target.path.startswith("terl") and _public(target.path):
                return target.path
        return None

    def _role(self, obj, match) -> str:
        short, name = match.group(2), match.group(3).strip()
        shown = name.rsplit(".", 1)[-1] if short else name
        target = self._target(obj, name.lstrip("."))
        return f"[`{shown}`][{target}]" if target else f"`{shown}`"

    def _rewrite(self, obj, text: str) -> str:
        text = "\n".join(_escape_refs(line) for line in text.split("\n"))
        text = ROLE.sub(lambda m: self._role(obj, m), text)
        return _blocks(text)


def _escape_refs(line: str) -> str:
    """``[a] [b]`` outside code is text (e.g. a matrix and its unit), not a Markdown
    reference link: escape the second bracket."""
    if line.startswith("    "):
        return line
    parts = line.split("`")
    for k in range(0, len(parts), 2):  # outside code spans
        parts[k] = re.sub(r"\]\s*\[", lambda m: m.group(0)[:-1] + "\\[", parts[k])
    return "`".join(parts)


def _blocks(text: str) -> str:
    lines, out, i = text.split("\n"), [], 0
    while i < len(lines):
        line = lines[i]
        if RST_RULE.match(line):
            j = i
            while j < len(lines) and lines[j].strip():
                j += 1
            out += ["```text", *lines[i:j], "```"]
            i = j
            continue
        if line.rstrip().endswith("::"):
            stripped = line.rstrip()[:-2].rstrip()
            if stripped:
                out.append(stripped + ":")
            j = i + 1
            while j < len(lines) and not lines[j].strip():
                j += 1
            block = []
            while j < len(lines) and (not lines[j].strip() or lines[j].startswith(" ")):
                block.append(lines[j])
                j += 1
            while block and not block[-1].strip():
                block.pop()
            if block:
                indent = min(len(b) - len(b.lstrip()) for b in block if b.strip())
                out += ["", "```", *[b[indent:] for b in block], "```", ""]
                i = j
                continue
            i += 1
            continue
        out.append(line)
        i += 1
    return "\n".join(out)
