#!/usr/bin/env bash
# One set-up path for every other command (`make setup`): creates the Python 3.11 venv, installs
# the pinned requirements, applies the ROS CMake path fix and builds the colcon workspace.
# Idempotent: every step checks whether it has work to do and says so.
#
# Environment overrides (used by the tests; defaults are right for users):
#   AVGEN_PYTHON        interpreter to create the venv with (default: python3.11)
#   AVGEN_VENV          venv directory (default: <repo>/.venv)
#   AVGEN_REQUIREMENTS  pinned requirements file (default: <repo>/requirements.txt)
#   AVGEN_SKIP_BUILD=1  stop after the Python environment (no colcon build)
set -uo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PY="${AVGEN_PYTHON:-python3.11}"
VENV="${AVGEN_VENV:-$ROOT/.venv}"
REQ="${AVGEN_REQUIREMENTS:-$ROOT/requirements.txt}"
LOGDIR="$VENV/setup-logs"
TOTAL=6
[ "${AVGEN_SKIP_BUILD:-0}" = 1 ] && TOTAL=4
N=0
START=$(date +%s%N)
elapsed() { awk -v a="$START" -v b="$(date +%s%N)" 'BEGIN { printf "%.1f", (b - a) / 1e9 }'; }

step() { N=$((N + 1)); printf 'setup: [%d/%d] %s ... ' "$N" "$TOTAL" "$1"; CURRENT="$1"; }
ok() { printf '%s\n' "${1:-ok}"; }
fail() {
  printf 'FAILED\n'
  printf "setup: step '%s' failed: %s\n" "$CURRENT" "$1" >&2
  exit 1
}

sha() { sha256sum | cut -d' ' -f1; }

# 1. Python 3.11 -------------------------------------------------------------------------------
step "find Python 3.11"
command -v "$PY" >/dev/null 2>&1 || fail "'$PY' not found on PATH; install Python 3.11 or set AVGEN_PYTHON"
ver=$("$PY" -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null) \
  || fail "'$PY' does not run"
[ "$ver" = "3.11" ] || fail "'$PY' is Python $ver; ROS 2 Jazzy wheels need 3.11 (set AVGEN_PYTHON)"
ok "$(command -v "$PY")"

# 2. venv --------------------------------------------------------------------------------------
step "create venv $VENV"
if [ -x "$VENV/bin/python" ] && [ "$("$VENV/bin/python" -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null)" = 3.11 ]; then
  ok "ok (exists)"
else
  rm -rf "$VENV"
  out=$("$PY" -m venv "$VENV" 2>&1) || fail "python -m venv: $(printf '%s' "$out" | tail -n 1)"
  ok
fi
mkdir -p "$LOGDIR"

# 3. requirements ------------------------------------------------------------------------------
step "install pinned requirements ($(basename "$REQ"))"
[ -r "$REQ" ] || fail "requirements file '$REQ' not found"
want=$(sha <"$REQ")
stamp="$VENV/.avgen-requirements.sha256"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  ok "ok (up to date)"
else
  log="$LOGDIR/pip.log"
  # The ROS wheels' .pth re-executes Python with LD_LIBRARY_PATH set; harmless for pip.
  # pip byte-compiles what it installs on one core (half of its time, torch's thousands of
  # modules); compileall does the same on every core. The .pyc files must exist: with
  # PYTHONDONTWRITEBYTECODE set, Python would otherwise compile torch again in every process.
  if ! "$VENV/bin/python" -m pip install --disable-pip-version-check --no-compile -r "$REQ" >"$log" 2>&1; then
    why=$(grep -m1 -E '^ERROR: ' "$log" | sed 's/^ERROR: //')
    [ -n "$why" ] || why=$(grep -v 'is ignored: it is neither' "$log" | tail -n 1)
    fail "pip: ${why:-unknown error} (full log: $log)"
  fi
  site=$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
  # a few vendored files are not Python 3.11 (pip skips them too): compileall's status is not ours
  "$VENV/bin/python" -m compileall -q -j 0 "$site" >"$LOGDIR/compileall.log" 2>&1 || true
  printf '%s\n' "$want" >"$stamp"
  ok
fi

# 4. CMake path fix ----------------------------------------------------------------------------
step "fix ROS CMake paths"
out=$("$VENV/bin/python" "$ROOT/tools/fix_cmake_paths.py" "$VENV" 2>&1) || fail "$(printf '%s' "$out" | tail -n 1)"
ok "$out"

[ "${AVGEN_SKIP_BUILD:-0}" = 1 ] && { printf 'setup: done in %s s\n' "$(elapsed)"; exit 0; }

# 5. colcon build ------------------------------------------------------------------------------
step "colcon build"
# Python sources are symlink-installed, so editing a module needs no rebuild. Rebuild only when
# something colcon installs changed: manifests, interfaces, data files, or the environment.
manifest=$(cd "$ROOT" && find src -type f \
  ! -path '*/__pycache__/*' ! -name '*.pyc' \
  ! -regex 'src/\([^/]*\)/\1/.*' ! -path 'src/*/test/*' -print | LC_ALL=C sort)
build_hash=$( { printf '%s\n' "$want"; (cd "$ROOT" && printf '%s\n' "$manifest" | xargs -d '\n' sha256sum); } | sha)
bstamp="$ROOT/install/.avgen-build.sha256"
if [ -f "$bstamp" ] && [ -d "$ROOT/build" ] && [ "$(cat "$bstamp")" = "$build_hash" ]; then
  ok "ok (up to date)"
else
  log="$LOGDIR/colcon.log"
  # shellcheck disable=SC1091
  if ! (cd "$ROOT" && source "$ROOT/tools/env.sh" --no-workspace \
        && colcon --log-base "$ROOT/log" build --symlink-install --base-paths src \
             --event-handlers console_cohesion+ console_direct- >"$log" 2>&1); then
    pkg=$(grep -m1 -oE 'Failed +<<< [A-Za-z0-9_]+' "$log" | awk '{print $3}')
    err=$(grep -m1 -iE '(error|exception)[: ]' "$log" | sed 's/^ *//')
    fail "package '${pkg:-?}' did not build: ${err:-see log} (full log: $log)"
  fi
  printf '%s\n' "$build_hash" >"$bstamp"
  ok
fi

# 6. compiled kernels --------------------------------------------------------------------------
step "compiled kernels"
# Numba compiles each kernel once per machine and caches it beside the sources; doing it here keeps
# that out of the first node, training or test. Idempotent: a warm cache loads in about a second.
klog="$LOGDIR/kernels.log"
if (cd "$ROOT" && "$ROOT/tools/run" ros2 run avgen_bringup kernels >"$klog" 2>&1); then
  ok "ok ($(grep -m1 '"total_s"' "$klog" | tr -dc '0-9.') s)"
else
  fail "the compiled kernels did not build: $(grep -m1 -iE 'error' "$klog" | sed 's/^ *//') (full log: $klog; AVGEN_KERNELS=reference runs without them)"
fi

printf 'setup: done in %s s; enter the ROS shell with: source %s/activate\n' "$(elapsed)" "$ROOT"
