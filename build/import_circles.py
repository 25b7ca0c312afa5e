#!/usr/bin/env python3
"""Finds import circles between source files: Rust modules and the page's
JavaScript modules. `./dev test` runs it; it exits non-zero on a circle.

Why: two files that import each other are one unit split in two (a reader
cannot understand either alone). The layering between crates is Cargo's to
enforce; inside a crate, and in `web/js`, nothing else checks it.

A file depends on another when it names an item defined there:
- Rust: `use` trees and inline paths (`crate::…`, `super::…`, `self::…`,
  or a child module's `child::item`), comments, strings and attributes
  aside. A path is resolved through the
  crate's module tree to the file that defines the item, following `pub use`
  re-exports to where the item is defined. A re-export is a name, not a use:
  a parent module that declares its children (`mod x;`) and re-exports their
  items as its facade is not in a circle with a child that uses the parent's
  own items; a parent whose code uses a child's item is.
- JavaScript: static `import … from "./x.js"` and dynamic `import("./x.js")`.

    build/import_circles.py [--verbose] [ROOT]   check the tree (default: the
                                                 repo); --verbose: every edge
                                                 inside each circle's group
    build/import_circles.py --self-test
"""

from __future__ import annotations

import os
import re
import sys
import tempfile
from pathlib import Path

IDENT = r"[A-Za-z_][A-Za-z0-9_]*"

# A re-export of another crate's item.
EXTERNAL = ("<external>",)


# ---------------------------------------------------------------- Rust text


def strip_rust(text: str) -> str:
    """The source with comments, string and char literals and attributes
    blanked (newlines kept), so braces and paths are code only."""
    out = []
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            i = n if j < 0 else j
        elif text.startswith("/*", i):
            depth, i = 1, i + 2
            while i < n and depth:
                if text.startswith("/*", i):
                    depth, i = depth + 1, i + 2
                elif text.startswith("*/", i):
                    depth, i = depth - 1, i + 2
                else:
                    out.append("\n" if text[i] == "\n" else "")
                    i += 1
        elif m := re.compile(r'b?r(#*)"').match(text, i):
            if i > 0 and (text[i - 1].isalnum() or text[i - 1] == "_"):
                out.append(c)
                i += 1
                continue
            end = '"' + m.group(1)
            j = text.find(end, m.end())
            j = n if j < 0 else j + len(end)
            out.append('""' + "\n" * text.count("\n", i, j))
            i = j
        elif c == '"':
            j = i + 1
            while j < n and text[j] != '"':
                j += 2 if text[j] == "\\" else 1
            out.append('""' + "\n" * text.count("\n", i, j))
            i = j + 1
        elif c == "'" and (m := re.compile(r"'(\\.[^']*|[^'\\])'").match(text, i)):
            out.append("' '")
            i = m.end()
        elif c == "#" and re.compile(r"#!?\[").match(text, i):
            # An attribute: skip to its closing bracket.
            depth, j = 0, text.index("[", i)
            while j < n:
                if text[j] == "[":
                    depth += 1
                elif text[j] == "]":
                    depth -= 1
                    if depth == 0:
                        break
                j += 1
            attr = text[i : j + 1]
            # `#[path = "…"]` matters to the module tree: keep it visible.
            if p := re.search(r'path\s*=\s*"([^"]+)"', attr):
                out.append(f"#path({p.group(1)})")
            out.append("\n" * attr.count("\n"))
            i = j + 1
        else:
            out.append(c)
            i += 1
    return "".join(out)


def split_top(s: str) -> list[str]:
    """Splits a use-tree group's inside at its top-level commas."""
    parts, depth, cur = [], 0, []
    for ch in s:
        if ch == "{":
            depth += 1
        elif ch == "}":
            depth -= 1
        if ch == "," and depth == 0:
            parts.append("".join(cur))
            cur = []
        else:
            cur.append(ch)
    parts.append("".join(cur))
    return [p.strip() for p in parts if p.strip()]


def expand_use(tree: str, prefix: tuple[str, ...] = ()) -> list[tuple[tuple[str, ...], str]]:
    """A use tree's leaves: (path, the name it binds; '*' for a glob)."""
    tree = re.sub(r"\s+", "", tree)
    if tree.startswith("::"):
        tree = tree[2:]
    if tree.startswith("{"):
        return [leaf for part in split_top(tree[1:-1]) for leaf in expand_use(part, prefix)]
    head, sep, rest = tree.partition("::")
    if sep and rest:
        return expand_use(rest, prefix + (head,))
    if tree == "*":
        return [(prefix, "*")]
    m = re.fullmatch(rf"({IDENT})(?:as({IDENT}))?", tree)
    if not m:
        return []
    name, alias = m.group(1), m.group(2)
    if name == "self":
        return [(prefix, alias or (prefix[-1] if prefix else "self"))]
    return [(prefix + (name,), alias or name)]


# ---------------------------------------------------------------- Rust tree


class Module:
    def __init__(self, path: tuple[str, ...], file: Path, dir_: Path):
        self.path = path  # from the crate root
        self.file = file  # the file its items are in
        self.dir = dir_  # where its `mod x;` children are
        self.children: dict[str, Module] = {}
        self.reexports: dict[str, tuple[str, ...]] = {}  # `use`d name -> absolute path
        self.globs: list[tuple[str, ...]] = []  # `use x::*` targets
        self.uses: list[tuple[str, ...]] = []  # absolute paths this module names


class Crate:
    def __init__(self, root: Path):
        self.files: set[Path] = set()
        self.root = self._module((), root, root.parent, strip_rust(root.read_text()))

    def _module(self, path, file: Path, dir_: Path, text: str) -> Module:
        module = Module(path, file, dir_)
        self.files.add(file)
        self._parse(module, text)
        return module

    def _parse(self, module: Module, text: str) -> None:
        i = 0
        pending_path = None
        token = re.compile(
            rf"#path\(([^)]*)\)|\b(?:pub(?:\([^)]*\))?\s+)?mod\s+({IDENT})\s*([;{{])"
            rf"|\b(pub(?:\([^)]*\))?\s+)?use\s+([^;]+);"
            rf"|(?<![:\w])((?:{IDENT})(?:\s*::\s*{IDENT})+)"
        )
        while m := token.search(text, i):
            i = m.end()
            if m.group(1) is not None:
                pending_path = m.group(1)
            elif m.group(2):
                name = m.group(2)
                if m.group(3) == ";":
                    file = self._child_file(module, name, pending_path)
                    if file is not None:
                        child_dir = file.parent if file.name == "mod.rs" or pending_path else file.with_suffix("")
                        module.children[name] = self._module(
                            module.path + (name,), file, child_dir, strip_rust(file.read_text())
                        )
                else:
                    close = matching_brace(text, m.end() - 1)
                    child = Module(module.path + (name,), module.file, module.dir / name)
                    module.children[name] = child
                    self._parse(child, text[m.end() : close])
                    i = close + 1
                pending_path = None
            elif m.group(5):
                public = m.group(4) is not None and m.group(4).strip() == "pub"
                for path, bound in expand_use(m.group(5)):
                    absolute = self._absolute(module, path)
                    # Every name a `use` binds is an alias a child may
                    # reach through `super::` (private ones too); only a
                    # private `use` is a use of the file it names.
                    if absolute is None:
                        # Another crate's item: defined in no file here.
                        if bound != "*":
                            module.reexports[bound] = EXTERNAL
                        continue
                    if not public:
                        module.uses.append(absolute)
                    if bound == "*":
                        module.globs.append(absolute)
                    else:
                        module.reexports[bound] = absolute
            elif m.group(6):
                path = tuple(re.sub(r"\s+", "", m.group(6)).split("::"))
                absolute = self._absolute(module, path)
                if absolute is not None:
                    module.uses.append(absolute)

    def _child_file(self, module: Module, name: str, explicit: str | None) -> Path | None:
        if explicit:
            base = module.file.parent
            f = (base / explicit).resolve()
            return f if f.exists() else None
        for f in (module.dir / f"{name}.rs", module.dir / name / "mod.rs"):
            if f.exists():
                return f
        return None

    def _absolute(self, module: Module, path: tuple[str, ...]) -> tuple[str, ...] | None:
        """`path` from the crate root; None for another crate's."""
        if not path:
            return None
        here = list(module.path)
        head = path[0]
        if head == "crate":
            return path[1:]
        if head in ("self", "super"):
            rest = list(path)
            while rest and rest[0] in ("self", "super"):
                if rest.pop(0) == "super":
                    if not here:
                        return None
                    here.pop()
            return tuple(here) + tuple(rest)
        # A 2018 path relative to this module (a child of it).
        if head in module.children or self._has_child(module, head):
            return tuple(here) + path
        return None

    @staticmethod
    def _has_child(module: Module, name: str) -> bool:
        # Children are parsed as they are met; a `use child::x` may come
        # before `mod child;`, so look at the files too.
        return (module.dir / f"{name}.rs").exists() or (module.dir / name / "mod.rs").exists()

    def module_at(self, path: tuple[str, ...]) -> Module | None:
        m = self.root
        for seg in path:
            m = m.children.get(seg)
            if m is None:
                return None
        return m

    def defining_file(self, path: tuple[str, ...], depth: int = 0) -> Path | None:
        """The file that defines what `path` names, re-exports followed."""
        m = self.root
        for k, seg in enumerate(path):
            if seg in m.children:
                m = m.children[seg]
                continue
            if m.reexports.get(seg) is EXTERNAL:
                return None
            if depth < 16 and seg in m.reexports:
                target = m.reexports[seg] + path[k + 1 :]
                if target != path:
                    return self.defining_file(target, depth + 1) or m.file
            if depth < 16:
                for glob in m.globs:
                    g = self.module_at(glob)
                    if g is not None and (seg in g.children or seg in g.reexports or defines(g, seg)):
                        return self.defining_file(glob + path[k:], depth + 1)
            return m.file
        return m.file

    def modules(self):
        stack = [self.root]
        while stack:
            m = stack.pop()
            yield m
            stack.extend(m.children.values())


_definitions: dict[Path, str] = {}


def defines(module: Module, name: str) -> bool:
    text = _definitions.setdefault(module.file, strip_rust(module.file.read_text()))
    return re.search(rf"\b(?:fn|struct|enum|trait|type|const|static|mod)\s+{re.escape(name)}\b", text) is not None


def matching_brace(text: str, open_at: int) -> int:
    depth = 0
    for j in range(open_at, len(text)):
        if text[j] == "{":
            depth += 1
        elif text[j] == "}":
            depth -= 1
            if depth == 0:
                return j
    return len(text) - 1


def rust_roots(repo: Path) -> list[Path]:
    roots = []
    for manifest in sorted(repo.glob("services/*/Cargo.toml")):
        base = manifest.parent
        roots += [p for p in (base / "src/lib.rs", base / "src/main.rs") if p.exists()]
        roots += sorted(base.glob("src/bin/*.rs"))
        for d in ("tests", "benches", "examples"):
            roots += sorted((base / d).glob("*.rs"))
            roots += sorted((base / d).glob("*/main.rs"))
    roots += sorted(repo.glob("tests/*/main.rs"))
    return roots


def rust_edges(repo: Path) -> dict[Path, set[Path]]:
    edges: dict[Path, set[Path]] = {}
    for root in rust_roots(repo):
        crate = Crate(root)
        for module in crate.modules():
            for path in module.uses:
                target = crate.defining_file(path)
                if target is not None and target != module.file:
                    edges.setdefault(module.file, set()).add(target)
    return edges


# ---------------------------------------------------------------- JavaScript


def js_edges(repo: Path) -> dict[Path, set[Path]]:
    edges: dict[Path, set[Path]] = {}
    spec = re.compile(r"""(?:\bimport\b[^'"();]*?\bfrom\s*|\bimport\s*\(\s*|\bimport\s+)["'](\.{1,2}/[^"']+)["']""")
    for f in sorted(repo.glob("web/**/*.js")):
        for m in spec.finditer(f.read_text()):
            target = (f.parent / m.group(1)).resolve()
            if target.exists() and target != f.resolve():
                edges.setdefault(f.resolve(), set()).add(target)
    return edges


# ---------------------------------------------------------------- circles


def circles(edges: dict[Path, set[Path]]) -> list[list[Path]]:
    """One circle through each of [`groups`]."""
    return [cycle_through(g, edges) for g in groups(edges)]


def groups(edges: dict[Path, set[Path]]) -> list[list[Path]]:
    """Strongly connected groups of more than one file (Tarjan)."""
    index: dict[Path, int] = {}
    low: dict[Path, int] = {}
    stack: list[Path] = []
    on: set[Path] = set()
    found: list[list[Path]] = []
    counter = [0]

    def visit(v: Path) -> None:
        # Iterative, so deep graphs do not hit the recursion limit.
        work = [(v, iter(sorted(edges.get(v, ()))))]
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        while work:
            node, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(edges.get(w, ())))))
                    break
                if w in on:
                    low[node] = min(low[node], index[w])
            else:
                work.pop()
                if work:
                    parent = work[-1][0]
                    low[parent] = min(low[parent], low[node])
                if low[node] == index[node]:
                    group = []
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        group.append(w)
                        if w == node:
                            break
                    if len(group) > 1:
                        found.append(sorted(group))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return sorted(found)


def cycle_through(group: list[Path], edges: dict[Path, set[Path]]) -> list[Path]:
    """One circle inside a strongly connected group, from its first file."""
    members = set(group)
    start = group[0]
    # Breadth-first from start back to start, inside the group.
    prev: dict[Path, Path] = {}
    frontier = [start]
    seen = {start}
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(edges.get(v, ())):
                if w == start:
                    path = [v]
                    while path[-1] != start:
                        path.append(prev[path[-1]])
                    return list(reversed(path))
                if w in members and w not in seen:
                    seen.add(w)
                    prev[w] = v
                    nxt.append(w)
        frontier = nxt
    return group


def check(repo: Path, verbose: bool = False) -> int:
    edges = rust_edges(repo)
    for k, v in js_edges(repo).items():
        edges.setdefault(k, set()).update(v)
    found = circles(edges)
    files = len(set(edges) | {t for ts in edges.values() for t in ts})
    if not found:
        print(f"import circles: none ({files} files that import another)")
        return 0
    for cycle in found:
        names = [os.path.relpath(p, repo) for p in cycle]
        print("import circle: " + " -> ".join(names + names[:1]), file=sys.stderr)
        if verbose:
            for group in groups(edges):
                if cycle[0] in group:
                    for a in group:
                        for b in sorted(edges.get(a, set()) & set(group)):
                            print(f"    {os.path.relpath(a, repo)} -> {os.path.relpath(b, repo)}", file=sys.stderr)
    print(f"error: {len(found)} import circle(s)", file=sys.stderr)
    return 1


# ---------------------------------------------------------------- self-test


def self_test() -> int:
    """The checker on small trees whose answer is known."""
    cases = {
        # A child using its parent's item while the parent uses the child's.
        "parent and child": ({"lib.rs": "mod a;\nuse a::X;\npub struct Y;", "a.rs": "use super::Y;\npub struct X;"}, 1),
        # Re-exports are followed: no circle when items live in their own files.
        "re-exports followed": (
            {"lib.rs": "mod a; mod b;\npub use a::X; pub use b::Y;", "a.rs": "pub struct X;", "b.rs": "use crate::X;\npub struct Y;"},
            0,
        ),
        # Siblings through groups and inline paths.
        "siblings": (
            {
                "lib.rs": "mod a; mod b;",
                "a.rs": "use crate::{b::{self, Y}};\npub struct X;",
                "b.rs": "pub struct Y;\nfn f() { let _ = crate::a::X; }",
            },
            1,
        ),
        # A parent's code naming its child's item by a relative path.
        "relative path": ({"lib.rs": "mod a;\npub struct S;\nfn f() { a::g(); }", "a.rs": "pub fn g() { let _ = crate::S; }"}, 1),
        # Comments and strings are not code.
        "comments": (
            {"lib.rs": "mod a; mod b;", "a.rs": "// use crate::b::Y;\nuse crate::b::Y; pub struct X;", "b.rs": 'pub struct Y; const S: &str = "crate::a::X"; /* crate::a::X */'},
            0,
        ),
        # A directory module, `super::super`, and an inline test module.
        "nested": (
            {
                "lib.rs": "mod t;\npub struct Top;",
                "t/mod.rs": "mod r;\npub struct H;\n#[cfg(test)]\nmod tests { use super::H; }",
                "t/r.rs": "use super::super::Top; use super::H;",
            },
            0,
        ),
        "nested circle": (
            {"lib.rs": "mod t;", "t/mod.rs": "mod r;\nuse r::R; pub struct H(R);", "t/r.rs": "use super::H; pub struct R;"},
            1,
        ),
        # Another crate's item re-exported by a module is defined in neither file.
        "external re-export": (
            {"lib.rs": "mod a; mod b;", "a.rs": "pub use other::Thing;\nfn f() { crate::b::g(); }", "b.rs": "use crate::a::Thing;\npub fn g() {}"},
            0,
        ),
        # A name the parent imports privately, reached by a child through `super::`.
        "private alias": (
            {"lib.rs": "mod a; mod p;", "a.rs": "pub struct A;", "p/mod.rs": "mod c;\nuse crate::a::A;\nfn f() { c::g(); }", "p/c.rs": "use super::A;\npub fn g() {}"},
            0,
        ),
        # A facade: the parent re-exports its child, the child uses the parent's error.
        "facade": (
            {"lib.rs": "mod t;", "t/mod.rs": "mod r;\npub use r::R; pub struct E;", "t/r.rs": "use super::E; pub struct R;"},
            0,
        ),
        "js": ({"//web/a.js": 'import { b } from "./b.js";', "//web/b.js": 'export const b = 1; const a = import("./a.js");'}, 1),
    }
    failed = 0
    for name, (files, expected) in cases.items():
        with tempfile.TemporaryDirectory() as tmp:
            repo = Path(tmp).resolve()
            src = repo / "services/x/src"
            for rel, text in files.items():
                p = repo / rel[2:] if rel.startswith("//") else src / rel
                p.parent.mkdir(parents=True, exist_ok=True)
                p.write_text(text)
            (repo / "services/x").mkdir(parents=True, exist_ok=True)
            (repo / "services/x/Cargo.toml").write_text("")
            edges = rust_edges(repo)
            for k, v in js_edges(repo).items():
                edges.setdefault(k, set()).update(v)
            got = len(circles(edges))
            if got != expected:
                failed += 1
                print(f"self-test {name}: {got} circle(s), expected {expected}", file=sys.stderr)
    if failed:
        return 1
    print(f"import circles self-test: {len(cases)} cases pass")
    return 0


def main() -> int:
    args = sys.argv[1:]
    if args == ["--self-test"]:
        return self_test()
    verbose = "--verbose" in args
    args = [a for a in args if a != "--verbose"]
    repo = Path(args[0]) if args else Path(__file__).resolve().parent.parent
    return check(repo.resolve(), verbose)


if __name__ == "__main__":
    sys.exit(main())
