#!/usr/bin/env python3
"""Checks that the files of a Rust module folder do not import each other in a cycle.

    python3 scripts/check_module_cycles.py [FOLDER ...]   (default: crates/ba-core/src/solver)

For each file `NAME.rs` (and `NAME/mod.rs`) of the folder, every path that names a sibling is
an edge `file -> sibling`: `use super::sibling…`, `super::sibling::item` inline, and
`crate::<path to folder>::sibling…`. Paths to an item the folder's `mod.rs` re-exports
(`super::Problem`, `crate::solver::solve`) are resolved through its `pub use` lines. Inside an
inline `mod … { }` (the unit tests), `super::` is the file itself and is not an edge. Prints the
graph and every cycle found (strongly connected components with more than one file, or a
file naming itself); exits 1 when there is one.
"""

import pathlib
import re
import sys


def strip_comments(text):
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    return "\n".join(re.sub(r"//.*", "", l) for l in text.splitlines())


def reexports(mod_rs, siblings):
    """Maps each item `pub use sibling::{A, B}` re-exports to its sibling."""
    out = {}
    text = strip_comments(mod_rs.read_text(encoding="utf-8"))
    for m in re.finditer(r"pub(?:\([^)]*\))?\s+use\s+(?:self::)?(\w+)::(\{[^}]*\}|\w+)\s*;", text):
        module, items = m.group(1), m.group(2)
        if module not in siblings:
            continue
        for item in re.findall(r"\w+", items):
            out[item] = module
    return out


def crate_path(folder):
    parts = folder.resolve().parts
    if "src" not in parts:
        return None
    rel = parts[len(parts) - 1 - parts[::-1].index("src") + 1 :]
    return "crate::" + "::".join(rel) if rel else "crate"


def edges_of(path, me, siblings, exported, prefix):
    text = strip_comments(path.read_text(encoding="utf-8"))
    found = set()
    depth = 0
    inline_mod_depths = []
    # Expand grouped imports `use super::{a::X, b}` into one path per leaf head.
    for line in text.splitlines():
        stripped = line.strip()
        if re.match(r"(pub(\([^)]*\))?\s+)?mod\s+\w+\s*\{", stripped):
            inline_mod_depths.append(depth)
        in_inline = bool(inline_mod_depths)
        heads = []
        for m in re.finditer(r"\bsuper::(\{[^}]*\}|\w+)", line):
            if in_inline:
                # `super::super::x` from a test module is the folder again.
                if line[: m.start()].endswith("super::"):
                    heads.extend(re.findall(r"\w+", m.group(1)))
                continue
            heads.extend(h for h in re.findall(r"(?:^|[{,\s])(\w+)", m.group(1).strip("{}")))
        if prefix:
            for m in re.finditer(re.escape(prefix) + r"::(\{[^}]*\}|\w+)", line):
                heads.extend(re.findall(r"(?:^|[{,\s])(\w+)", m.group(1).strip("{}")))
        for h in heads:
            target = h if h in siblings else exported.get(h)
            if target and target != "super":
                found.add(target)
        depth += line.count("{") - line.count("}")
        while inline_mod_depths and depth <= inline_mod_depths[-1]:
            inline_mod_depths.pop()
    found.discard(me) if me not in found else None
    return found


def sccs(graph):
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def check(folder):
    files = {}
    for f in sorted(folder.iterdir()):
        if f.suffix == ".rs" and f.name != "mod.rs":
            files[f.stem] = f
        elif f.is_dir() and (f / "mod.rs").exists():
            files[f.name] = f / "mod.rs"
    siblings = set(files)
    mod_rs = folder / "mod.rs"
    exported = reexports(mod_rs, siblings) if mod_rs.exists() else {}
    prefix = crate_path(folder)
    graph = {m: edges_of(p, m, siblings, exported, prefix) for m, p in files.items()}
    print(f"{folder}: {len(files)} files")
    for m in sorted(graph):
        print(f"  {m:12s} -> {', '.join(sorted(graph[m])) or '-'}")
    cycles = [c for c in sccs(graph) if len(c) > 1]
    cycles += [[m] for m in graph if m in graph[m]]
    for c in cycles:
        print(f"  CYCLE: {' <-> '.join(c)}")
    if not cycles:
        print("  no import cycle")
    return not cycles


def main():
    folders = [pathlib.Path(a) for a in sys.argv[1:]] or [pathlib.Path("crates/ba-core/src/solver")]
    ok = all([check(f) for f in folders])
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
