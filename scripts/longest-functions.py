#!/usr/bin/env python3
"""The longest functions in armprior's non-test Rust code, by lines from `fn` to its closing brace.

    scripts/longest-functions.py            # the 15 longest, and a summary line
    scripts/longest-functions.py --most 40  # more rows
    scripts/longest-functions.py --over 80  # every function longer than 80 lines

Non-test code is every `.rs` file of the workspace's members outside `tests/`, `benches/` and
`examples/`, less what stands inside a `#[cfg(test)]` item (the unit-test modules). A
function's length counts every line of its span, blank and comment lines included, as a reader
scrolls it; a closure or nested function counts inside the one that holds it.

Written by hand, with a small lexer, because what it needs is one number a function, from a
script anyone can run with the Python the set-up already needs: a Rust parser (syn,
rust-code-analysis) would mean a build or a download for it. The lexer knows what can hide a
brace: line and nested block comments, strings, raw strings, byte strings, and character
literals (told from lifetimes).
"""

import argparse
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SKIP_DIRS = {"tests", "benches", "examples", "target", ".deps"}


def rust_files():
    """The tracked .rs files outside test, bench and example folders."""
    out = subprocess.run(
        ["git", "-C", str(ROOT), "ls-files", "*.rs"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.split()
    return [p for p in out if not SKIP_DIRS.intersection(Path(p).parts[:-1])]


def code_only(text):
    """`text` with comments, strings and character literals blanked to spaces (newlines kept),
    so that braces and keywords in what is left are the code's own."""
    out = list(text)
    i, n = 0, len(text)

    def blank(a, b):
        for k in range(a, b):
            if out[k] != "\n":
                out[k] = " "

    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            blank(i, j)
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
            blank(i, j)
            i = j
        elif m := re.compile(r'b?r(#*)"').match(text, i):
            if i and (text[i - 1].isalnum() or text[i - 1] == "_"):
                i += 1  # an identifier ending in r or br, as in `for"` (never valid) or `bar`
                continue
            end = '"' + m.group(1)
            j = text.find(end, m.end())
            j = n if j < 0 else j + len(end)
            blank(i, j)
            i = j
        elif c == '"':
            j = i + 1
            while j < n and text[j] != '"':
                j += 2 if text[j] == "\\" else 1
            blank(i, j + 1)
            i = j + 1
        elif c == "'":
            # A character literal ('x', '\n', '\u{1F600}', '{') or a lifetime ('a, 'static).
            m = re.compile(r"'(\\(u\{[0-9a-fA-F]+\}|x[0-9a-fA-F]{2}|.)|[^\\'])'").match(text, i)
            if m:
                blank(i, m.end())
                i = m.end()
            else:
                i += 1
        else:
            i += 1
    return "".join(out)


def matching(code, open_at):
    """The index of the brace that closes the one at `open_at`."""
    depth = 0
    for k in range(open_at, len(code)):
        if code[k] == "{":
            depth += 1
        elif code[k] == "}":
            depth -= 1
            if depth == 0:
                return k
    return len(code) - 1


def test_spans(code):
    """The (start, end) character spans of `#[cfg(test)]` items."""
    spans = []
    for m in re.finditer(r"#\[cfg\(test\)\]", code):
        brace, semi = code.find("{", m.end()), code.find(";", m.end())
        if brace < 0 or (0 <= semi < brace):
            continue  # `#[cfg(test)] use ...;` or `mod tests;`
        spans.append((m.start(), matching(code, brace)))
    return spans


FN = re.compile(r"\bfn\s+([A-Za-z_][A-Za-z0-9_]*)")


def functions(path):
    """(lines, name, first line) of each function in the file's non-test code, outermost only."""
    text = (ROOT / path).read_text()
    code = code_only(text)
    tests = test_spans(code)
    found, covered = [], -1
    for m in FN.finditer(code):
        if m.start() <= covered or any(a <= m.start() <= b for a, b in tests):
            continue
        brace, semi = code.find("{", m.end()), code.find(";", m.end())
        if brace < 0 or (0 <= semi < brace):
            continue  # a declaration without a body (a trait's, or an extern one)
        end = matching(code, brace)
        covered = end
        first = code.count("\n", 0, m.start()) + 1
        last = code.count("\n", 0, end) + 1
        found.append((last - first + 1, m.group(1), first))
    return found


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--most", type=int, default=15, help="how many rows (default 15)")
    ap.add_argument("--over", type=int, help="list every function longer than this many lines")
    args = ap.parse_args()
    rows = []
    for path in rust_files():
        rows += [(lines, f"{path}:{line}", name) for lines, name, line in functions(path)]
    rows.sort(key=lambda r: (-r[0], r[1]))
    shown = [r for r in rows if r[0] > args.over] if args.over is not None else rows[: args.most]
    for lines, where, name in shown:
        print(f"{lines:5}  {name}  {where}")
    if not rows:
        sys.exit("no Rust functions found: run it from inside the armprior checkout")
    lengths = sorted(r[0] for r in rows)
    over = {k: sum(1 for x in lengths if x > k) for k in (50, 100)}
    print(
        f"{len(rows)} functions in non-test code; the longest {lengths[-1]} lines, "
        f"the median {lengths[len(lengths) // 2]}; {over[50]} over 50 lines, {over[100]} over 100"
    )


if __name__ == "__main__":
    main()
