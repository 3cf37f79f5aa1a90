#!/usr/bin/env python3
"""List the Rust functions longer than a limit, with their line counts.

    python3 scripts/long_functions.py [--limit 120] [PATH ...]   (default: crates/)

A function's span runs from its `fn` line to the line of its closing brace, found by counting
braces outside strings, chars and comments. Test modules (`#[cfg(test)] mod tests`) and
`tests.rs` files are included; pass --skip-tests to leave them out. Rough but enough for a list:
raw strings with braces and macro-generated functions are not special-cased.
"""

import argparse
import pathlib
import re
import sys

FN = re.compile(r"^\s*(pub(\([^)]*\))?\s+)?(const\s+)?(async\s+)?(unsafe\s+)?(extern\s+\"[^\"]*\"\s+)?fn\s+([A-Za-z_][A-Za-z0-9_]*)")


def strip(line, state):
    """Returns the line with strings, chars and comments blanked; `state` carries block comments."""
    out = []
    i = 0
    n = len(line)
    while i < n:
        if state["block"]:
            j = line.find("*/", i)
            if j < 0:
                return "".join(out)
            state["block"] = False
            i = j + 2
            continue
        c = line[i]
        if state["str"]:
            if c == "\\":
                i += 2
                continue
            if c == '"':
                state["str"] = False
            i += 1
            continue
        if line.startswith("//", i):
            break
        if line.startswith("/*", i):
            state["block"] = True
            i += 2
            continue
        if c == '"':
            state["str"] = True
            i += 1
            continue
        if c == "'":
            m = re.match(r"'(\\.|[^\\'])'", line[i:])
            if m:
                i += len(m.group(0))
                continue
        out.append(c)
        i += 1
    return "".join(out)


def functions(path):
    lines = path.read_text(encoding="utf-8").splitlines()
    state = {"block": False, "str": False}
    clean = [strip(l, state) for l in lines]
    found = []
    for start, text in enumerate(clean):
        m = FN.match(text)
        if not m:
            continue
        depth = 0
        opened = False
        for k in range(start, len(clean)):
            for ch in clean[k]:
                if ch == "{":
                    depth += 1
                    opened = True
                elif ch == "}":
                    depth -= 1
                elif ch == ";" and not opened and depth == 0:
                    break  # a declaration without a body
            else:
                if opened and depth == 0:
                    found.append((m.group(7), start + 1, k - start + 1))
                    break
                continue
            break
    return found


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("paths", nargs="*", default=["crates"])
    ap.add_argument("--limit", type=int, default=120)
    ap.add_argument("--skip-tests", action="store_true")
    args = ap.parse_args()
    rows = []
    for root in args.paths:
        root = pathlib.Path(root)
        files = [root] if root.is_file() else sorted(root.rglob("*.rs"))
        for f in files:
            if args.skip_tests and (f.name == "tests.rs" or "tests" in f.parts):
                continue
            for name, line, length in functions(f):
                if length > args.limit:
                    rows.append((length, f"{f}:{line}", name))
    rows.sort(key=lambda r: (-r[0], r[1]))
    for length, where, name in rows:
        print(f"{length:5d}  {name:40s} {where}")
    print(f"{len(rows)} functions over {args.limit} lines", file=sys.stderr)


if __name__ == "__main__":
    main()
