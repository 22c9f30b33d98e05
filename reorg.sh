#!/usr/bin/env bash
# sim/ reorganised (issue 27, item 5): one commit, re-runnable on main after other branches merge.
#
#   sim/              the plant and its instruments (stays): rig model (rig, native, csrc/),
#                     parameters (rigparams, rigs/), conditions, the swept-sine analyzer and the
#                     measurement, the recorder's rules (steady) and the verdicts, camcheck
#   sim/experiments/  the paper's experiments on the rig: closedloop, tracking, table3, validate,
#                     validate_suite, rig_margin, calibrate
#   sim/boards/       the generated firmware run against the rig: emulator (batch, in C),
#                     realtime (paced to the wall clock, pty / TCP), pil (QEMU), ptylink
#   sim/campaign/     the robustness campaigns (already a sub-package; unchanged)
#
# What it does, in order: refuses a dirty tree; refuses a sim/*.py that is in neither list below
# (a module added since: put it in PLANT or MOVE first); turns every relative import under sim/
# into an absolute one (so that a moved file imports what it imported before); `git mv`s the
# modules; rewrites every old dotted name (sim.X) and path (sim/X.py) in every .py .toml .md .j2
# .cfg .txt .json .c .h, Makefile and .ci/run of the repository; writes the two sub-packages' __init__.py,
# sim/__init__.py's docstring, the README layout bullet and the import-linter contract; renders
# the docs; checks (every module imports, ruff, import-linter); commits.
#
# Usage: ./reorg.sh [--no-commit]     (from the repository's top; idempotent: a second run finds
# nothing to move and exits 0 without a commit).  No compatibility shim is left at the old paths:
# the store keys by the source digest of the code (module names included), so a moved module makes
# new keys and no stored artefact names a module (JSON, .npy/.npz, C sources, no pickles).
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
PY=${PY:-/work/main/.venv/bin/python}
[ -x "$PY" ] || PY=.venv/bin/python
COMMIT=1; [ "${1:-}" = "--no-commit" ] && COMMIT=0

# module -> sub-package
declare -A MOVE=(
  [closedloop]=experiments [tracking]=experiments [table3]=experiments [validate]=experiments
  [validate_suite]=experiments [rig_margin]=experiments [calibrate]=experiments
  [emulator]=boards [realtime]=boards [pil]=boards [ptylink]=boards
)
PLANT="__init__ analyzer camcheck conditions measure native rig rigparams steady verdicts"

if ! git diff --quiet || ! git diff --cached --quiet; then
  echo "reorg.sh: the work tree has uncommitted changes: commit or stash them first" >&2; exit 2
fi
todo=()
for f in sim/*.py; do
  m=$(basename "$f" .py)
  if [ -n "${MOVE[$m]:-}" ]; then todo+=("$m"); continue; fi
  case " $PLANT " in *" $m "*) ;; *)
    echo "reorg.sh: sim/$m.py is in neither MOVE nor PLANT: classify it at the top of reorg.sh" >&2; exit 2;;
  esac
done
if [ ${#todo[@]} -eq 0 ]; then echo "reorg.sh: nothing to move (already reorganised)"; exit 0; fi
map=""
for m in "${!MOVE[@]}"; do map+="$m=${MOVE[$m]} "; done

# 1. relative imports under sim/ -> absolute (before the move, while each file's package is known)
"$PY" - <<'EOF'
import pathlib, re
for path in sorted(pathlib.Path("sim").rglob("*.py")):
    pkg = list(path.parent.parts)                      # ['sim'] or ['sim', 'campaign']
    if path.name == "__init__.py":
        pass                                           # its package is its folder, as for a module
    text = path.read_text()
    def absolute(m):
        dots, rest = m.group(2), m.group(3) or ""
        base = pkg[:len(pkg) - (len(dots) - 1)]
        name = ".".join(base + ([rest] if rest else []))
        return f"{m.group(1)}from {name} import"
    new = re.sub(r"^(\s*)from (\.+)([\w.]*) import", absolute, text, flags=re.M)
    if new != text:
        path.write_text(new)
EOF

# 2. the move
mkdir -p sim/experiments sim/boards
for m in "${todo[@]}"; do git mv "sim/$m.py" "sim/${MOVE[$m]}/$m.py"; done
for m in "${todo[@]}"; do
  # PROJECT = Path(__file__).resolve().parents[1]: one folder deeper now
  sed -i 's/Path(__file__)\.resolve()\.parents\[1\]/Path(__file__).resolve().parents[2]/' "sim/${MOVE[$m]}/$m.py"
done

# 3. every old name, everywhere it is written
"$PY" - "$map" <<'EOF'
import pathlib, re, subprocess, sys
move = dict(kv.split("=") for kv in sys.argv[1].split())
files = subprocess.run(["git", "ls-files"], capture_output=True, text=True, check=True).stdout.split()
files = [f for f in files if re.search(r"(\.(py|toml|md|j2|cfg|txt|ini|json|c|h)|(^|/)Makefile|^\.ci/run)$", f)]
names = "|".join(sorted(move, key=len, reverse=True))
dotted = re.compile(rf"\bsim\.({names})\b")
slashed = re.compile(rf"\bsim/({names})\.py\b")
from_sim = re.compile(rf"^(\s*)from sim import ({names})\b(.*)$", re.M)
changed = 0
for f in files:
    p = pathlib.Path(f)
    if not p.is_file():
        continue
    text = p.read_text()
    new = dotted.sub(lambda m: f"sim.{move[m.group(1)]}.{m.group(1)}", text)
    new = slashed.sub(lambda m: f"sim/{move[m.group(1)]}/{m.group(1)}.py", new)
    def one(m):
        if "," in m.group(3):
            raise SystemExit(f"reorg.sh: {f}: '{m.group(0).strip()}' names several modules: split it by hand")
        return f"{m.group(1)}from sim.{move[m.group(2)]} import {m.group(2)}{m.group(3)}"
    new = from_sim.sub(one, new)
    if new != text:
        p.write_text(new)
        changed += 1
print(f"reorg.sh: rewrote old module names in {changed} files")
EOF

# 4. the sub-packages, sim's docstring, the README's layout bullet, the contract
cat > sim/experiments/__init__.py <<'EOF'
"""The paper's experiments on the rig model: the Python closed loop with the reference controller
(closedloop), cam tracking to steady state (tracking), Table III on either engine (table3: the
Python loop or the generated C of sim.boards.emulator), the closed-loop validation of Tables I-II
(validate, validate_suite), the step gain margin (rig_margin) and the rig model's identification
from a measured FRF family (calibrate).

They import the plant (sim), and the boards where a case runs on the generated C; the boards
import tracking's case (TrackingCase, the eq. 21 prediction) back: one experiment, two engines.
"""
EOF
cat > sim/boards/__init__.py <<'EOF'
"""The generated firmware run against the rig model: a board without the board.

emulator: batch, all in C (one cffi call per run; the firmware library through
generator.codegen.hostlib); realtime: the same paced to the wall clock at 2 kHz behind a pty or a
loopback TCP socket carrying the board's UART bytes; pil: the Cortex-M4F build on QEMU's
mps2-an386, the rig on the host; ptylink: the pty helper both real-time boards share.
"""
EOF
"$PY" - <<'EOF'
import pathlib, re
p = pathlib.Path("sim/__init__.py")
text = p.read_text()
doc = '''"""The plant side: the nonlinear electrohydraulic rig and its instruments.

Here: the rig model (rig, its C core in csrc/ loaded with cffi by native), its parameter files
(rigparams, rigs/), the operating conditions, the swept-sine analyzer and the six-amplitude
measurement, the recorder's steady-state rule (steady), the verdicts on a run, and camcheck.
The experiments on it are sim.experiments, the generated firmware run against it sim.boards,
the robustness campaigns sim.campaign.

Imports generator.core, generator.design, generator.reference and generator.codegen (the suite,
the reference controller and the generated firmware it runs against the rig); never the command
line, the reporting or the supervisor.  The plant imports none of its sub-packages (the
import-linter contract in pyproject.toml).
"""'''
new = re.sub(r'^""".*?"""', lambda m: doc, text, count=1, flags=re.S)
p.write_text(new)

readme = pathlib.Path("docs/src/README.md.j2")
text = readme.read_text()
bullet = '''- `sim/`: the plant and its instruments: the rig model (C in `sim/csrc/` + cffi), its parameter
  files (`sim/rigs/`), operating conditions, the swept-sine measurement, the steady-state rule and
  the verdicts. `sim/experiments/`: the paper's experiments (closed loop, tracking, Table III,
  validation, calibration); `sim/boards/`: the generated firmware against the rig (batch emulator,
  real time on a pty/socket, PIL on QEMU; the emulator loads the firmware with
  `generator/codegen/hostlib.py`); `sim/campaign/`: robustness campaigns (`examples/` holds
  campaign files).
'''
new, n = re.subn(r"^- `sim/`:.*?(?=^- `)", lambda m: bullet, text, count=1, flags=re.M | re.S)
if n != 1:
    raise SystemExit("reorg.sh: docs/src/README.md.j2: no '- `sim/`:' bullet found: update the layout by hand")
readme.write_text(new)

pp = pathlib.Path("pyproject.toml")
text = pp.read_text()
contract = '''
[[tool.importlinter.contracts]]
name = "sim: the plant and its instruments import none of its experiments, boards or campaigns"
type = "forbidden"
source_modules = ["sim.analyzer", "sim.camcheck", "sim.conditions", "sim.measure", "sim.native",
                  "sim.rig", "sim.rigparams", "sim.steady", "sim.verdicts"]
forbidden_modules = ["sim.experiments", "sim.boards", "sim.campaign"]
'''
if "the plant and its instruments import none" not in text:
    anchor = '[[tool.importlinter.contracts]]\nname = "reading a suite'
    if anchor not in text:
        raise SystemExit("reorg.sh: pyproject.toml: contract anchor not found: add the sim contract by hand")
    text = text.replace(anchor, contract.lstrip("\n") + "\n" + anchor, 1)
    pp.write_text(text)
EOF

# 5. render, check, commit
PYTHONPATH=$PWD "$PY" -m generator.cli docs --render-only >/dev/null 2>&1 || \
  PYTHONPATH=$PWD "$(dirname "$PY")/hydracam" docs --render-only
PYTHONPATH=$PWD "$PY" - <<'EOF'
import importlib, pathlib
bad = []
for p in sorted(pathlib.Path("sim").rglob("*.py")):
    name = ".".join(p.with_suffix("").parts).removesuffix(".__init__")
    try:
        importlib.import_module(name)
    except Exception as e:                             # noqa: BLE001 - report every failure
        bad.append(f"{name}: {e}")
if bad:
    raise SystemExit("reorg.sh: modules that do not import:\n  " + "\n  ".join(bad))
EOF
"$(dirname "$PY")/ruff" check -q . 
PYTHONPATH=$PWD "$(dirname "$PY")/lint-imports" --no-cache >/dev/null || PYTHONPATH=$PWD "$(dirname "$PY")/lint-imports" --no-cache
git add -A sim pyproject.toml docs README.md
git add -u
if [ $COMMIT = 1 ]; then
  git commit -q -m "sim/ reorganised (issue 27 item 5, by reorg.sh): the plant and its instruments stay in sim/; the experiments (closedloop, tracking, table3, validate, validate_suite, rig_margin, calibrate) in sim/experiments/, the firmware run against the rig (emulator, realtime, pil, ptylink) in sim/boards/; every old name rewritten, no shim; a forbidden contract keeps the plant from importing them"
  echo "reorg.sh: committed $(git rev-parse --short HEAD)"
fi
