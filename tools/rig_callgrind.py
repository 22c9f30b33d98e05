"""Instructions of the bench's `rig model` call (10 s of a 1 mm, 10 Hz sine through hc_rig_run on
the default rig), counted by callgrind (deterministic, unlike wall time on a shared machine).

    .venv/bin/python tools/rig_callgrind.py --scheme 2 --substeps 3        # this tree's rig.c
    .venv/bin/python tools/rig_callgrind.py --rev a23f594 --scheme 1 --substeps 10

It writes a C driver with the rig's parameters (the fields the chosen rig.h has), compiles it with
rig.c at -O2 and prints the instructions collected inside hc_rig_run (issue 28, docs/calibrate.md).
"""
from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DRIVER = """#include <math.h>
#include <stdio.h>
#include "rig.h"
static const hc_rig_params P = {
%s
};
static double u[20000], y[20000];
static hc_rig r;
int main(void)
{
    for (int k = 0; k < 20000; k++) u[k] = 1e-3 * sin(6.283185307179586 * 10.0 * 5e-4 * k);
    if (hc_rig_check(&P) != 0) return 2;
    hc_rig_init(&r, &P, 0);
    hc_rig_run(&r, u, 20000, y, NULL, NULL);
    printf("%%.17g\\n", y[19999]);
    return 0;
}
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rev", default="", help="git revision whose sim/csrc/rig.c and rig.h to count (default: this tree)")
    ap.add_argument("--scheme", type=float, default=2.0)
    ap.add_argument("--substeps", type=float, default=3.0)
    a = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from sim.rigparams import load_rig
    for tool in ("gcc", "valgrind"):
        if shutil.which(tool) is None:
            print(f"rig_callgrind: {tool} not found (make toolchain)", file=sys.stderr)
            return 2
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for name in ("rig.c", "rig.h"):
            text = (subprocess.run(["git", "show", f"{a.rev}:sim/csrc/{name}"], cwd=ROOT, check=True,
                                   capture_output=True, text=True).stdout
                    if a.rev else (ROOT / "sim" / "csrc" / name).read_text())
            (work / name).write_text(text)
        header = (work / "rig.h").read_text().split("} hc_rig_params;")[0]
        fields = set(re.findall(r"double (\w+);", header))
        values = load_rig().with_values(integrator_scheme=a.scheme, integrator_substeps=a.substeps).values
        init = ",\n".join(f"    .{k} = {v!r}" for k, v in values.items() if k in fields)
        (work / "drv.c").write_text(DRIVER % init)
        subprocess.run(["gcc", "-std=c99", "-O2", "-I", str(work), str(work / "rig.c"), str(work / "drv.c"),
                        "-o", str(work / "drv"), "-lm"], check=True)
        out = subprocess.run(["valgrind", "--tool=callgrind", "--toggle-collect=hc_rig_run",
                              f"--callgrind-out-file={work / 'cg.out'}", str(work / "drv")],
                             capture_output=True, text=True, check=True)
        m = re.search(r"Collected : (\d+)", out.stderr)
        if not m:
            print("rig_callgrind: no count in callgrind's output", file=sys.stderr)
            return 1
        print(f"{int(m.group(1)) / 1e6:.1f} M instructions in hc_rig_run "
              f"({a.rev or 'this tree'}, scheme {a.scheme:g}, {a.substeps:g} sub-steps)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
