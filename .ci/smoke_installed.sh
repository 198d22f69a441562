#!/usr/bin/env bash
# Smoke test of an installed dexbench (a wheel installed WITHOUT extras), the way a new user gets it: from an
# empty temporary folder outside the checkout, no PYTHONPATH, a fresh DEXBENCH_HOME.
#
#   .ci/smoke_installed.sh VENV        # VENV: the venv the wheel was installed into
#
# Needs DEXBENCH_ASSET_SOURCE (a local mesh folder here; the default is the network). Every step checks what it
# printed or wrote, not just its exit status; all steps run, then the script fails if any did.
set -uo pipefail
[ $# -eq 1 ] && [ -x "$1/bin/python" ] || { echo "usage: $0 VENV (a venv with dexbench installed)" >&2; exit 2; }
venv=$(cd "$1" && pwd)
export PATH="$venv/bin:$PATH" VIRTUAL_ENV="$venv"
unset PYTHONPATH PYTHONHOME PYTHONSTARTUP
work=$(mktemp -d -t dexbench-smoke.XXXXXX)
trap 'rm -rf "$work"' EXIT
cd "$work"
export DEXBENCH_HOME="$work/home"
export MUJOCO_GL="${MUJOCO_GL:-egl}"
OBJ=cube               # small and verified: prepares in about a second (convex hull and CoACD)
COL=convex_hull
failed=()

# step NAME EXPECTED_EXIT CHECK -- COMMAND...: run COMMAND (stdout -> out, stderr -> err), then require its exit
# status and the python expression CHECK over `out`, `err` (str), `rc` (int), `load(path)` (a JSON file) and `glob`;
# say what went wrong otherwise.
step() {
  local name=$1 want=$2 check=$3 rc start
  shift 4
  start=$(date +%s.%N)
  "$@" >"$work/out" 2>"$work/err" </dev/null
  rc=$?
  local secs
  secs=$(python -c "print(f'{$(date +%s.%N) - $start:.1f}')")
  if [ "$rc" -eq "$want" ] && RC=$rc CHECK=$check python - "$work/out" "$work/err" <<'EOF'
import glob, json, os, sys
out, err = (open(p, errors="replace").read() for p in sys.argv[1:3])
load = lambda path: json.load(open(path))  # noqa: E731
rc = int(os.environ["RC"])
try:
    ok = eval(os.environ["CHECK"])
except Exception as exc:  # e.g. the file the command should have written is not there
    print(f"      check raised {type(exc).__name__}: {exc}")
    ok = False
sys.exit(0 if ok else 1)
EOF
  then
    echo "ok    $name (${secs} s)"
  else
    failed+=("$name")
    echo "FAIL  $name (${secs} s): \`$*\` exited $rc (want $want); required: $check"
    echo "----- stdout (last 20 lines)"; tail -n 20 "$work/out"
    echo "----- stderr (last 20 lines)"; tail -n 20 "$work/err"
    echo "-----"
  fi
}

site=$(python -c "import sysconfig; print(sysconfig.get_paths()['purelib'])")
version=$(python -c "import importlib.metadata as m; print(m.version('dexbench'))")
echo "smoke: dexbench $version from $site, in $work"

step "the installed package is the one imported (not the checkout), without torch; import writes nothing" 0 \
  "out.splitlines() == ['$site/dexbench/__init__.py', 'no torch', 'no DEXBENCH_HOME']" -- python -c "
import importlib.util as u, os, dexbench
print(dexbench.__file__)
print('no torch' if u.find_spec('torch') is None else 'torch')
print('DEXBENCH_HOME created' if os.path.exists(os.environ['DEXBENCH_HOME']) else 'no DEXBENCH_HOME')
"

step "\`dexbench\` is the venv's console script" 0 "out.strip() == '$venv/bin/dexbench'" -- bash -c "command -v dexbench"

step "its requirements are all installed (pip check)" 0 "'No broken requirements' in out" -- python -m pip check

step "dexbench --version" 0 "out.split()[:2] == ['dexbench', '$version']" -- dexbench --version

step "dexbench assets prepare --objects $OBJ --collision $COL" 0 "'prepared 1 object(s)' in err" -- \
  dexbench assets prepare --objects "$OBJ" --collision "$COL" --quiet

step "dexbench assets prepare --objects $OBJ (the default collision: CoACD)" 0 "'prepared 1 object(s) (coacd)' in err" -- \
  dexbench assets prepare --objects "$OBJ" --quiet

step "dexbench assets list: $OBJ is ready" 0 "json.loads(out)['objects'] == {'$OBJ': 'ready'}" -- \
  dexbench assets list --objects "$OBJ" --collision "$COL" --json

step "gymnasium.make / reset / step of one id (default kwargs), seeded" 0 "out.strip().endswith('make-reset-step ok')" -- python -c "
import gymnasium, numpy as np, dexbench
env = gymnasium.make(dexbench.env_id('$OBJ'))
obs, info = env.reset(seed=0)
assert env.observation_space.contains(obs), 'reset observation outside observation_space'
obs, reward, terminated, truncated, info = env.step(np.zeros(env.action_space.shape, np.float32))
assert env.observation_space.contains(obs) and reward in (0.0, 1.0) and not terminated, (reward, terminated)
assert {'is_success', 'rotation_error'} <= set(info), sorted(info)
again, _ = gymnasium.make(dexbench.env_id('$OBJ')).reset(seed=0)
first, _ = env.reset(seed=0)
assert all(np.array_equal(first[k], again[k]) for k in first), 'same seed, different reset'
print(env.spec.id, 'make-reset-step ok')
"

# The result's layout belongs to the eval harness: check only what any version of it says (objects, collision, a rate).
step "dexbench eval --policy random on $OBJ (one episode)" 0 \
  "[r['object'] for r in load('r.json')['results']] == ['$OBJ'] and '\"collision\": \"$COL\"' in json.dumps(load('r.json')) and 0 <= load('r.json')['aggregates']['final_success']['mean']['estimate'] <= 1 and 'r.json:' in out + err" -- \
  dexbench eval --policy random --objects "$OBJ" --collision "$COL" --episodes 1 --quiet --out r.json

# Without --track the result lands on the track of its settings: convex_hull's is hull, CoACD's the full track.
TRACK=$([ "$COL" = convex_hull ] && echo hull || echo full)
step "dexbench leaderboard validate r.json" 0 "out.startswith('r.json: valid; track $TRACK')" -- dexbench leaderboard validate r.json

step "dexbench leaderboard build outside a checkout: an error, not an empty table" 2 \
  "'--root' in err and 'Traceback' not in err and '|' not in out" -- dexbench leaderboard build

mkdir lb   # a leaderboard of one's own: --root names an existing folder
step "dexbench leaderboard submit --root lb" 0 "len(glob.glob('lb/entries/*.json')) == 1 and glob.glob('lb/entries/*.json')[0] in out" -- \
  dexbench leaderboard submit r.json --root lb

step "dexbench leaderboard build --root lb" 0 "'| random' in out or '|random' in out" -- dexbench leaderboard build --root lb

if python -c "import importlib.util as u, sys; sys.exit(u.find_spec('torch') is None)"; then
  failed+=("dexbench train without the train extra")   # with torch here it would start training: do not run it
  echo "FAIL  dexbench train without the train extra: torch is installed in $venv, so the extra's absence is untested"
else
  step "dexbench train without the train extra: one line, exit 2" 2 \
    "err.strip().count(chr(10)) == 0 and 'pip install \"dexbench[train]\"' in err and 'Traceback' not in err" -- \
    dexbench train oracle --object "$OBJ"
  step "dexbench train --help without the train extra: the install hint, exit 2" 2 \
    "'pip install \"dexbench[train]\"' in err and 'unrecognized' not in err" -- \
    dexbench train --help
fi

if [ ${#failed[@]} -gt 0 ]; then
  echo "smoke: ${#failed[@]} step(s) failed:"; printf '  - %s\n' "${failed[@]}"
  exit 1
fi
echo "smoke: all steps passed"
