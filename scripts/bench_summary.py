# SPDX-License-Identifier: MIT
"""What the bench summaries (nn_summary.py, rt_summary.py) share: the options --results and
--suffix, the bench's JSON read from --results, its tables written beside it."""
import argparse
import json
import os


def load(doc, name):
    """Parses the command line; returns (options, data of {results}/{name}{suffix}.json)."""
    ap = argparse.ArgumentParser(description=doc.split("\n")[0])
    ap.add_argument("--results", default="docs/results")
    ap.add_argument("--suffix", default="", help=f"{name}SUFFIX.json -> {name}SUFFIX.md (a repeat run)")
    a = ap.parse_args()
    with open(os.path.join(a.results, f"{name}{a.suffix}.json")) as f:
        return a, json.load(f)


def write(a, name, lines):
    """Writes the tables to {results}/{name}{suffix}.md and prints them."""
    with open(os.path.join(a.results, f"{name}{a.suffix}.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))
