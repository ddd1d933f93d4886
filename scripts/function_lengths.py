#!/usr/bin/env python3
# SPDX-License-Identifier: MIT
"""Lists the functions in host/ and kernels/ longer than a limit (default 80 lines, issue 17),
counted from the line of the name to the closing brace. A function may be longer where its file
says why: a comment `nkd: long function NAME: REASON` anywhere in the file. Exit 1 when any other
function is longer (the ctest `function_lengths` runs it).

A brace-matching reader, not a compiler: a definition is a line at the file's outer brace level
(namespaces and class bodies do not count) whose text up to its `{` has a `(` and is not a type, namespace or
control statement; comments, strings and character literals are skipped when braces are counted.

Usage: scripts/function_lengths.py [--limit N] [--json] [paths...]"""
import argparse
import json
import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
EXTS = {".cpp", ".h", ".cl", ".clh"}
NOT_FUNCTIONS = re.compile(r"^\s*(namespace|struct|class|enum|union|extern|if|for|while|switch|do|else|return|"
                           r"static_assert|typedef|using|template\s*<[^>]*>\s*(struct|class))\b")


def strip(text):
    """The text with comments, strings and character literals replaced by spaces (lines kept)."""
    out, i, n = [], 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            out.append(" " * (j - i))
            i = j
        elif text.startswith("/*", i):
            j = text.find("*/", i + 2)
            j = n if j < 0 else j + 2
            out.append(re.sub(r"[^\n]", " ", text[i:j]))
            i = j
        elif c == 'R' and text.startswith('R"', i):
            m = re.match(r'R"([^(]*)\(', text[i:])
            end = text.find(")" + m.group(1) + '"', i) if m else -1
            j = n if end < 0 else end + len(m.group(1)) + 2
            out.append(re.sub(r"[^\n]", " ", text[i:j]))
            i = j
        elif c in "\"'":
            j = i + 1
            while j < n and text[j] != c:
                j += 2 if text[j] == "\\" else 1
            out.append(" " * (min(j + 1, n) - i))
            i = j + 1
        else:
            out.append(c)
            i += 1
    return "".join(out)


def functions(path):
    """(name, first line, lines) of every function definition in a file."""
    src = strip(path.read_text(errors="replace"))
    # Preprocessor lines (with their continuations) are not code here.
    src = re.sub(r"(?m)^[ \t]*#(?:[^\n]*\\\n)*[^\n]*", lambda m: re.sub(r"[^\n]", " ", m.group(0)), src)
    found, stack, head_start = [], [], 0  # stack: "ns", "fn" or "block" per open brace
    for pos, ch in enumerate(src):
        if ch not in "{};":
            continue
        outer = all(kind[0] == "ns" for kind in stack)
        if ch == "{":
            head = src[head_start:pos].strip()
            # Namespaces and class bodies hold functions; their braces are not function bodies.
            if outer and (re.match(r"^(namespace|extern)\b", head) or
                          re.match(r"^(template\s*<.*>\s*)?(struct|class|union)\b[^(]*$", head, re.S)):
                stack.append(("ns",))
            elif outer and "(" in head and not NOT_FUNCTIONS.match(head) and not head.endswith("="):
                names = re.findall(r"([~\w:]+)\s*\(", head)
                first = head_start + len(src[head_start:pos]) - len(src[head_start:pos].lstrip())
                stack.append(("fn", names[0] if names else "?", src.count("\n", 0, first) + 1))
            else:
                stack.append(("block",))
        elif ch == "}" and stack:
            kind = stack.pop()
            if kind[0] == "fn":
                found.append((kind[1], kind[2], src.count("\n", 0, pos) + 1 - kind[2] + 1))
        if ch in "{};":
            head_start = pos + 1
    return found


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--limit", type=int, default=80)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("paths", nargs="*", default=["host", "kernels"])
    a = ap.parse_args()
    long, excused = [], []
    for base in a.paths:
        base = (ROOT / base) if not pathlib.Path(base).is_absolute() else pathlib.Path(base)
        for f in sorted(p for p in base.rglob("*") if p.suffix in EXTS and p.is_file()):
            text = f.read_text(errors="replace")
            reasons = dict(re.findall(r"nkd: long function (\S+): (.*)", text))
            for name, line, n in functions(f):
                if n <= a.limit:
                    continue
                rel = str(f.relative_to(ROOT))
                entry = {"file": rel, "line": line, "function": name, "lines": n}
                short = name.split("::")[-1]
                if name in reasons or short in reasons:
                    entry["why"] = reasons.get(name, reasons.get(short))
                    excused.append(entry)
                else:
                    long.append(entry)
    if a.json:
        print(json.dumps({"limit": a.limit, "longer": long, "excused": excused}, indent=2))
    else:
        for e in long:
            print(f"{e['file']}:{e['line']}: {e['function']} has {e['lines']} lines (limit {a.limit})")
        for e in excused:
            print(f"{e['file']}:{e['line']}: {e['function']} has {e['lines']} lines, excused: {e['why']}")
        print(f"{len(long)} function(s) over {a.limit} lines, {len(excused)} excused by their files")
    return 1 if long else 0


if __name__ == "__main__":
    sys.exit(main())
