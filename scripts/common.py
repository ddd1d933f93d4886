# SPDX-License-Identifier: MIT
"""What the report scripts and benches share: the repository's paths, the study flags (--nkd,
--scenes, --out), the shared scenes' manifest, running `nkd build ... --json`, and markdown tables.

Used from scripts/ (``from common import ...``) and from bench/*.py (which put scripts/ on the path).
"""
import argparse
import json
import os
import subprocess
import time

ROOT = os.path.abspath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))


def default_scenes():
    """The shared scenes' folder: NKD_SCENES, else ../shared/scenes (from the repository's root, where
    the studies run, so the commands they record read the same on every machine)."""
    return os.environ.get("NKD_SCENES", "../shared/scenes")


def study_parser(doc, nkd=True, scenes=True, out=True):
    """An ArgumentParser with the module's docstring as its help and the flags every study takes."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    if nkd:
        ap.add_argument("--nkd", default="build/bin/nkd", help="the nkd binary")
    if scenes:
        ap.add_argument("--scenes", default=default_scenes(), help="folder with the .glb scenes and MANIFEST.tsv")
    if out:
        ap.add_argument("--out", default="docs/results", help="where the results go")
    return ap


def study_main(doc, measure, report, add_args=None):
    """A study's command line: the study flags, --report (the report from the committed results
    only) and any of its own (add_args(parser)); runs measure(args) unless --report, then report(args),
    from the repository's root."""
    ap = study_parser(doc, nkd=False)
    ap.add_argument("--report", action="store_true", help="the report and chart only")
    if add_args:
        add_args(ap)
    args = ap.parse_args()
    os.chdir(ROOT)
    if not args.report:
        measure(args)
    report(args)


def manifest(scenes_dir):
    """The rows of SCENES/MANIFEST.tsv as dicts keyed by its header (file, name, kind, triangles, ...);
    triangles as an int."""
    path = os.path.join(scenes_dir, "MANIFEST.tsv")
    with open(path) as f:
        lines = [line.rstrip("\n").split("\t") for line in f if line.strip()]
    header, rows = lines[0], []
    for cols in lines[1:]:
        row = dict(zip(header, cols))
        if "triangles" in row:
            row["triangles"] = int(row["triangles"])
        rows.append(row)
    return rows


def scene_files(scenes_dir, only=None):
    """The manifest's scene files, in its order; `only`: a collection of names to keep (None: all)."""
    return [r["file"] for r in manifest(scenes_dir) if not only or r["file"] in only]


def nkd_build(nkd, args):
    """Runs `nkd build ARGS --json`; returns its JSON report with the command and the wall seconds added."""
    cmd = [nkd, "build"] + [str(x) for x in args] + ["--json"]
    t = time.time()
    report = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
    report["command"] = " ".join(cmd)
    report["wall_s"] = time.time() - t
    return report


def md_table(header, rows, align=None):
    """Markdown table lines: `header` a list of column titles, `rows` lists of cells (str() each),
    `align` a string of 'l'/'r' per column (default: the first left, the rest right)."""
    align = align or "l" + "r" * (len(header) - 1)
    rule = ["---" if a == "l" else "---:" for a in align]
    out = ["| " + " | ".join(header) + " |", "|" + "|".join(rule) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return out
