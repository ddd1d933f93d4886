# SPDX-License-Identifier: MIT
"""What the report scripts share: running `nkd build ... --json` and keeping its report."""
import json
import subprocess
import time


def nkd_build(nkd, args):
    """Runs `nkd build ARGS --json`; returns its JSON report with the command and the wall seconds added."""
    cmd = [nkd, "build"] + [str(x) for x in args] + ["--json"]
    t = time.time()
    report = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
    report["command"] = " ".join(cmd)
    report["wall_s"] = time.time() - t
    return report
