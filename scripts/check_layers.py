#!/usr/bin/env python3
"""The learner crate's layers, checked: no module reaches a higher layer, and no circle.

    scripts/check_layers.py [SRC]      # default learner/src; exit 1 on a violation
    scripts/check_layers.py --self-test

Layers, lowest first (as `learner/src/lib.rs` lists them): the base (`error`, `rng`,
`config`, `platform`, the crate root's items), `algo`, `envclient`, `runtime`, `cmd`. A
unit is a base module or a layer's child (`runtime::learner`, `algo::model`); the check
reads every path a file names, not only `use` lines: `crate::...` (grouped `{...}` trees
included), `super::...` and `self::...`, resolved against the module they appear in, inline
modules (`mod tests { use super::*; }`) included. A unit may use units of its own layer or
lower ones; the units must form no circle. Comments and string literals are skipped.
"""

from __future__ import annotations

import re
import sys
import tempfile
from pathlib import Path

LAYERS = ["base", "algo", "envclient", "runtime", "cmd"]
BASE = {"error", "rng", "config", "platform"}


def strip_comments_and_strings(text: str) -> str:
    """`text` with comments and string/char literals blanked (newlines kept)."""
    out = []
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            i = j
        elif text.startswith("/*", i):
            depth, j = 1, i + 2
            while j < n and depth:
                if text.startswith("/*", j):
                    depth, j = depth + 1, j + 2
                elif text.startswith("*/", j):
                    depth, j = depth - 1, j + 2
                else:
                    j += 1
            out.append("\n" * text.count("\n", i, j))
            i = j
        elif c == "r" and re.match(r'r#*"', text[i : i + 10]) and not text[i - 1 : i].isalnum():
            hashes = re.match(r"r(#*)\"", text[i:]).group(1)
            end = text.find('"' + hashes, i + 2 + len(hashes))
            end = n if end < 0 else end + 1 + len(hashes)
            out.append('""' + "\n" * text.count("\n", i, end))
            i = end
        elif c == '"':
            j = i + 1
            while j < n and text[j] != '"':
                j += 2 if text[j] == "\\" else 1
            out.append('""' + "\n" * text.count("\n", i, j))
            i = j + 1
        elif c == "'" and re.match(r"'(\\.|[^\\'])'", text[i : i + 4]):
            m = re.match(r"'(\\.|[^\\'])'", text[i : i + 4])
            out.append("' '")
            i += len(m.group(0))
        else:
            out.append(c)
            i += 1
    return "".join(out)


def file_module(src: Path, path: Path) -> list[str]:
    parts = list(path.relative_to(src).parts)
    if parts == ["lib.rs"] or parts == ["main.rs"]:
        return []
    last = parts.pop()
    if last != "mod.rs":
        parts.append(last[:-3])
    return parts


TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*|::|[{}(),;*]|\S")


def path_trees(tokens: list[str], i: int) -> tuple[list[list[str]], int]:
    """The paths of the tree starting at tokens[i] (after a `::`), and the index after it."""
    if i < len(tokens) and tokens[i] == "{":
        paths, i = [], i + 1
        while i < len(tokens) and tokens[i] != "}":
            sub, i = path_trees(tokens, i)
            paths.extend(sub)
            if i < len(tokens) and tokens[i] == ",":
                i += 1
            elif i < len(tokens) and tokens[i] == "as":
                i += 2
                if i < len(tokens) and tokens[i] == ",":
                    i += 1
        return paths, i + 1
    if i < len(tokens) and re.match(r"[A-Za-z_*]", tokens[i]):
        head = tokens[i]
        if i + 2 < len(tokens) and tokens[i + 1] == "::":
            rest, j = path_trees(tokens, i + 2)
            return [[head] + r for r in rest] or [[head]], j
        return [[head]], i + 1
    return [[]], i


def references(text: str, module: list[str]) -> list[list[str]]:
    """Absolute paths (from the crate root) that `text`, the file of `module`, names."""
    tokens = TOKEN.findall(strip_comments_and_strings(text))
    inline: list[tuple[str, int]] = []  # (name, brace depth at which it opened)
    depth, found = 0, []
    i = 0
    while i < len(tokens):
        t = tokens[i]
        if t == "{":
            depth += 1
        elif t == "}":
            depth -= 1
            while inline and inline[-1][1] > depth:
                inline.pop()
        elif t == "mod" and i + 2 < len(tokens) and tokens[i + 2] == "{":
            inline.append((tokens[i + 1], depth + 1))
        elif t in ("crate", "super", "self") and i + 1 < len(tokens) and tokens[i + 1] == "::":
            if i > 0 and tokens[i - 1] == "::":  # `foo::self::...` is not a root
                i += 1
                continue
            here = module + [name for name, _ in inline]
            base = [] if t == "crate" else list(here)
            j = i
            while tokens[j] == "super" and j + 1 < len(tokens) and tokens[j + 1] == "::":
                base = base[:-1]
                j += 2
            if tokens[j] in ("crate", "self"):
                j += 2
            paths, end = path_trees(tokens, j)
            for p in paths:
                found.append(base + [s for s in p if s not in ("self", "*")])
            i = end
            continue
        i += 1
    return found


def unit_of(path: list[str], submodules: dict[str, set[str]]) -> str | None:
    if not path:
        return None
    head = path[0]
    if head in submodules:
        if len(path) > 1 and path[1] in submodules[head]:
            return f"{head}::{path[1]}"
        return head
    if head in BASE:
        return head
    return "(root)"


def rank(unit: str) -> int:
    head = unit.split("::")[0]
    return LAYERS.index(head) if head in LAYERS else 0


def check(src: Path) -> list[str]:
    files = sorted(p for p in src.rglob("*.rs") if p.name != "main.rs")
    submodules: dict[str, set[str]] = {layer: set() for layer in LAYERS[1:]}
    for f in files:
        mod = file_module(src, f)
        if len(mod) >= 2 and mod[0] in submodules:
            submodules[mod[0]].add(mod[1])
    edges: dict[str, set[str]] = {}
    problems = []
    for f in files:
        mod = file_module(src, f)
        here = unit_of(mod, submodules) if mod else None
        if here is None:
            continue
        for ref in references(f.read_text(errors="replace"), mod):
            there = unit_of(ref, submodules)
            if there is None or there == here:
                continue
            edges.setdefault(here, set()).add(there)
            if rank(there) > rank(here):
                problems.append(
                    f"{f.relative_to(src)}: {here} ({LAYERS[rank(here)]}) reaches up to "
                    f"{there} ({LAYERS[rank(there)]}) by {'::'.join(ref)}"
                )
    problems.extend(f"import circle: {' -> '.join(c)}" for c in circles(edges))
    return problems


def circles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected groups of more than one unit (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                out.append(sorted(group))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def self_test() -> None:
    """The check finds what it must: an inline upward call, a grouped use, a test fixture
    borrowed through `super::super`, and a circle inside one layer; and passes clean code."""
    cases = {
        "inline upward call": ({"algo/sac.rs": "fn f() { crate::runtime::x::g(); }"}, "reaches up"),
        "grouped use": ({"algo/sac.rs": "use crate::{config::C, cmd::bench::B};"}, "reaches up"),
        "test module via super::super": (
            {
                "algo/model/enc.rs": "#[cfg(test)]\n"
                "mod tests { use super::super::super::super::runtime::f; }"
            },
            "reaches up",
        ),
        "circle": (
            {
                "runtime/a.rs": "use crate::runtime::b::X;",
                "runtime/b.rs": "fn f() { super::a::y(); }",
            },
            "circle",
        ),
        "clean": (
            {
                "runtime/a.rs": "use crate::algo::sac::S; // crate::cmd::x\n"
                'const S: &str = "crate::cmd::y";',
                "algo/sac.rs": "#[cfg(test)]\nmod tests { use super::*; use crate::config::C; }",
            },
            None,
        ),
    }
    for name, (files, expect) in cases.items():
        with tempfile.TemporaryDirectory() as tmp:
            root = Path(tmp)
            for rel, text in {"lib.rs": "", **files}.items():
                (root / rel).parent.mkdir(parents=True, exist_ok=True)
                (root / rel).write_text(text)
            for layer in LAYERS[1:]:
                (root / layer).mkdir(exist_ok=True)
                (root / layer / "mod.rs").touch()
            problems = check(root)
            if expect is None:
                assert not problems, (name, problems)
            else:
                assert any(expect in p for p in problems), (name, problems)
    print("check_layers: self-test passed")


def main() -> int:
    if sys.argv[1:] == ["--self-test"]:
        self_test()
        return 0
    src = Path(sys.argv[1] if len(sys.argv) > 1 else "learner/src")
    if not src.is_dir():
        sys.exit(f"{src}: not a directory")
    problems = check(src)
    for p in problems:
        print(p)
    if problems:
        return 1
    print(f"{src}: layers {' < '.join(LAYERS)} respected, no import circle")
    return 0


if __name__ == "__main__":
    sys.exit(main())
