"""Griffe extension for the documentation site: ripjax's docstrings in Markdown.

ripjax's docstrings are Google-style (``Args:``, ``Returns:``) but written with reStructuredText
inline markup: Sphinx roles (:func:`simulate`, :class:`~ripjax.trajectory.Trajectory`), ``literals``,
``text::`` before a literal block, and one simple table (``ripjax/params.py``).  mkdocstrings renders
docstrings as Markdown, so before they are parsed this extension rewrites, in every docstring of the
package:

* a role into a cross-reference ``[`name`][full.path]``.  A relative target (``step``,
  ``ClosedLoop.rhs``) is resolved the way Python would resolve the name in the docstring's module or
  class (its own members, then its imports); a target that is neither under ``ripjax`` nor
  resolvable there but is an importable module elsewhere (``jax.sharding.Mesh``,
  ``string.Template``) is external and becomes plain code, because the site is built offline with
  no inventories.  Every other target stays a cross-reference, so a reference to something that does
  not exist, or is not documented on any page, makes ``mkdocs build --strict`` fail ("Could not find
  cross-reference target");
* a trailing ``::`` into ``:`` (the indented block after it is already a Markdown code block);
* an rST simple table (``====  ====`` borders) into a Markdown table.

It also documents the constants a module assigns by tuple unpacking (``HELD, FELL, BLEW_UP = 0, 1, 2``
followed by a docstring), which griffe does not record, so that references to them resolve.

Nothing here changes the package; it only runs inside ``mkdocs build``.
"""

from __future__ import annotations

import ast
import importlib.util
import re

import griffe

ROLE = re.compile(r":(?:py:)?(?:func|meth|class|mod|data|attr|obj|exc|const|type):`(~?)([\w.]+)(?:\(\))?`")
BORDER = re.compile(r"^(\s*)(=+)((?:\s+=+)+)\s*$")


# top-level names of other packages the docstrings refer to; anything else importable counts too
EXTERNAL = frozenset({
    "argparse", "bokeh", "cma", "collections", "control", "dataclasses", "fcntl", "functools", "jax", "jaxlib",
    "json", "math", "matplotlib", "np", "numba", "numpy", "optax", "os", "pathlib", "playwright", "scipy",
    "string", "tomli", "tomllib", "tqdm", "typing",
})


def _is_external(first: str) -> bool:
    if first == "ripjax":
        return False
    if first in EXTERNAL:  # known without importing (the docs can build without ripjax's dependencies)
        return True
    try:
        return importlib.util.find_spec(first) is not None
    except (ImportError, ValueError):
        return False


def _scopes(obj: griffe.Object):
    """The objects whose members a name in ``obj``'s docstring may refer to, innermost first."""
    scope = obj if obj.is_module or obj.is_class else obj.parent
    while scope is not None:
        yield scope
        scope = scope.parent


def _resolve(obj: griffe.Object, target: str) -> str | None:
    """The full path of ``target`` as seen from ``obj``'s docstring, or ``None`` if it is external."""
    if target == "ripjax" or target.startswith("ripjax."):
        return target
    first, _, rest = target.partition(".")
    for scope in _scopes(obj):
        if scope.name == first and scope.is_module and scope.parent is None:
            return target
        member = scope.members.get(first)
        if member is not None:
            base = member.target_path if member.is_alias else member.path
            if not (base == "ripjax" or base.startswith("ripjax.")):
                return None  # an imported outside name (jax, numpy, ...)
            return f"{base}.{rest}" if rest else base
        if scope.is_module:  # names are looked up in the module, not in enclosing packages
            break
    if _is_external(first):
        return None
    return target  # unresolved: left for autorefs to report


def _roles(obj: griffe.Object, text: str) -> str:
    def repl(m: re.Match) -> str:
        tilde, target = m.group(1), m.group(2)
        shown = target.rsplit(".", 1)[-1] if tilde else target
        path = _resolve(obj, target)
        if path is None:
            return f"`{shown}`"
        return f"[`{shown}`][{path}]"

    return ROLE.sub(repl, text)


def _literal_blocks(text: str) -> str:
    out = []
    for line in text.split("\n"):
        stripped = line.rstrip()
        if stripped.endswith("::") and not stripped.endswith(":::"):
            head = stripped[:-2]
            line = head.rstrip() + ":" if head.strip() else ""
        out.append(line)
    return "\n".join(out)


def _tables(text: str) -> str:
    lines = text.split("\n")
    out: list[str] = []
    i = 0
    while i < len(lines):
        m = BORDER.match(lines[i])
        if not m:
            out.append(lines[i])
            i += 1
            continue
        indent = m.group(1)
        border = lines[i]
        spans = [(s.start(), s.end()) for s in re.finditer(r"=+", border)]
        # the table runs to the third border line (top, below the header, bottom)
        j, borders = i + 1, [i]
        while j < len(lines) and len(borders) < 3:
            if lines[j].strip() and BORDER.match(lines[j]):
                borders.append(j)
            j += 1
        if len(borders) < 3:
            out.append(lines[i])
            i += 1
            continue

        def cells(line: str) -> list[str]:
            row = []
            for k, (a, _) in enumerate(spans):
                b = spans[k + 1][0] if k + 1 < len(spans) else len(line)
                row.append(line[a:b].strip())
            return row

        header = [cells(l) for l in lines[borders[0] + 1:borders[1]] if l.strip()]
        rows: list[list[str]] = []
        for line in lines[borders[1] + 1:borders[2]]:
            if not line.strip():
                continue
            c = cells(line)
            if rows and not c[0]:  # continuation of the previous row
                rows[-1] = [f"{p} {q}".strip() for p, q in zip(rows[-1], c)]
            else:
                rows.append(c)
        head = [" ".join(col).strip() for col in zip(*header)] if header else [""] * len(spans)
        out.append("")
        out.append(indent + "| " + " | ".join(head) + " |")
        out.append(indent + "|" + "---|" * len(head))
        out.extend(indent + "| " + " | ".join(r) + " |" for r in rows)
        out.append("")
        i = borders[2] + 1
    return "\n".join(out)


def convert(obj: griffe.Object, text: str) -> str:
    return _roles(obj, _literal_blocks(_tables(text)))


def _walk(obj: griffe.Object):
    yield obj
    for member in obj.members.values():
        if member.is_alias:
            continue
        yield from _walk(member)


class RstToMarkdown(griffe.Extension):
    """Rewrite the reST markup of every docstring of a loaded package (see the module docstring)."""

    def on_module_members(self, *, node, mod: griffe.Module, **kwargs) -> None:
        body = getattr(node, "body", None)
        if not isinstance(node, ast.Module) or body is None:
            return
        for k, stmt in enumerate(body):
            if not (isinstance(stmt, ast.Assign) and len(stmt.targets) == 1
                    and isinstance(stmt.targets[0], ast.Tuple) and isinstance(stmt.value, ast.Tuple)
                    and len(stmt.targets[0].elts) == len(stmt.value.elts)
                    and all(isinstance(t, ast.Name) for t in stmt.targets[0].elts)):
                continue
            doc = None
            nxt = body[k + 1] if k + 1 < len(body) else None
            if (isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant)
                    and isinstance(nxt.value.value, str)):
                doc = griffe.Docstring(ast.get_docstring(ast.Module(body=[nxt], type_ignores=[]), clean=True)
                                       or nxt.value.value, lineno=nxt.lineno, endlineno=nxt.end_lineno)
            for target, value in zip(stmt.targets[0].elts, stmt.value.elts):
                if target.id in mod.members:
                    continue
                attr = griffe.Attribute(target.id, value=ast.unparse(value), lineno=stmt.lineno,
                                        endlineno=stmt.end_lineno, docstring=doc)
                attr.labels.add("module-attribute")
                mod.set_member(target.id, attr)
                if doc is not None:
                    doc.parent = attr

    def on_package(self, *, pkg: griffe.Module, **kwargs) -> None:
        for obj in _walk(pkg):
            if obj.docstring is not None:
                obj.docstring.value = convert(obj, obj.docstring.value)
