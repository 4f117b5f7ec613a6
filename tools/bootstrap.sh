#!/usr/bin/env bash
# tools/bootstrap.sh [bench]: one-command set-up of this repo (make setup calls it).
#   .venv/        python3 -m venv, then pip install -r requirements/ros.txt -c requirements/lock.txt
#                 and tools/fix_wheel_cmake.py, redone when the requirements, the lock or that
#                 script change (or .venv is gone);
#   install/      colcon build --symlink-install of arm_kinematics and arm_kinematics_interfaces,
#                 redone when package.xml, setup.py/cfg, resource/, config/, msg_examples/, the
#                 interface package or the venv change (edits to arm_kinematics/*.py need none);
#   .venv/bin/arm-kinematics   a generated shim: tools/env.sh, then the installed console script;
#   chromium      Debian's package, for the browser tests, when missing and run as root;
#   bench         also pip install -r requirements/bench.txt (make bench).
# Stamps under .stamps/ hold a hash of each step's inputs, so a re-run with nothing changed takes
# well under a second. Needs python3 (3.11 or 3.12) with venv and headers, cmake, make, cc, c++;
# everything else comes from PyPI. Writes only inside the repo (pip's cache: .cache/pip).
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
venv="$repo/.venv"
stamps="$repo/.stamps"
export PIP_CACHE_DIR="$repo/.cache/pip" PIP_DISABLE_PIP_VERSION_CHECK=1

say() { echo "bootstrap: $*"; }
die() { echo "bootstrap: error: $*" >&2; exit 1; }
# Hash of the named files' paths and contents (directories: every file below them; missing
# ones, like an empty folder that git did not check out, count as empty).
inputs_hash() {
  local p existing=()
  for p in "$@"; do [ -e "$p" ] && existing+=("$p"); done
  find "${existing[@]}" -type f -not -name '*.pyc' -print0 | sort -z | xargs -0 sha256sum \
    | sha256sum | cut -c1-16
}
stamp_ok() { [ -f "$stamps/$1" ] && [ "$(cat "$stamps/$1")" = "$2" ]; }
# Run a noisy command with its output in .stamps/<name>.log, shown only if it fails.
quiet() {
  local name=$1; shift
  "$@" > "$stamps/$name.log" 2>&1 || { tail -n 40 "$stamps/$name.log" >&2; die "$name failed (log: .stamps/$name.log)"; }
}
# Build tools come from Debian's packages: installed here when running as root with apt-get
# (a fresh machine, CI), else the error names the apt-get line to run.
debian_install() {
  [ "$(id -u)" = 0 ] && command -v apt-get > /dev/null || return 1
  say "apt-get install $*"
  mkdir -p "$stamps"
  { apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q "$@"; } \
    > "$stamps/apt.log" 2>&1 || { tail -n 20 "$stamps/apt.log" >&2; return 1; }
}
mkdir -p "$stamps"
# One bootstrap at a time per checkout (parallel make targets would race on .venv and install/).
exec 9> "$stamps/lock"
flock 9

# (a) The venv. A missing one invalidates every stamp made with it.
if [ ! -x "$venv/bin/python" ]; then
  py="${PYTHON:-python3}"
  command -v "$py" > /dev/null || die "$py not found"
  say "creating .venv with $("$py" -V 2>&1)"
  rm -rf "$venv" "$stamps"/venv "$stamps"/venv-id "$stamps"/build "$stamps"/bench
  "$py" -m venv "$venv" 2> /dev/null || { debian_install python3-venv && "$py" -m venv "$venv"; } \
    || die "python3 -m venv failed (Debian: apt-get install python3-venv)"
fi
. "$repo/tools/env.sh"

# (b, c) The packages, exactly as locked, and the wheels' CMake files fixed for this interpreter.
venv_key="$(inputs_hash requirements/ros.txt requirements/lock.txt tools/fix_wheel_cmake.py)"
if ! stamp_ok venv "$venv_key" || [ ! -f "$stamps/venv-id" ]; then
  say "installing requirements/ros.txt (pinned by requirements/lock.txt) into .venv"
  quiet pip "$venv/bin/python" -m pip install -r requirements/ros.txt -c requirements/lock.txt
  quiet fix_wheel_cmake "$venv/bin/python" tools/fix_wheel_cmake.py
  # A new install changes the build's key too (the random part), forcing a rebuild.
  echo "$venv_key" > "$stamps/venv"
  head -c 8 /dev/urandom | od -An -tx1 | tr -d ' \n' > "$stamps/venv-id"
fi

# (d) The colcon build, against the venv prefix only.
# bringup.py: setup.py's console scripts come from its node list.
build_key="$(inputs_hash package.xml setup.py arm_kinematics/bringup.py setup.cfg resource \
  config msg_examples arm_kinematics_interfaces tools/bootstrap.sh)-$(cat "$stamps/venv-id")"
exe="install/arm_kinematics/lib/arm_kinematics/arm-kinematics"
if ! stamp_ok build "$build_key" || [ ! -f install/setup.sh ] || [ ! -f "$exe" ]; then
  missing=()
  for tool in cmake make cc c++; do command -v "$tool" > /dev/null || missing+=("$tool"); done
  if [ ${#missing[@]} -gt 0 ]; then
    debian_install cmake build-essential \
      || die "${missing[*]} not found (Debian: apt-get install cmake build-essential)"
  fi
  has_headers() {
    python -c 'import os, sysconfig; os.stat(sysconfig.get_paths()["include"] + "/Python.h")' \
      2> /dev/null
  }
  has_headers || { debian_install python3-dev && has_headers; } \
    || die "Python headers missing (Debian: apt-get install python3-dev)"
  say "colcon build (arm_kinematics, arm_kinematics_interfaces)"
  rm -f "$stamps/build"
  # --symlink-install leaves links to files since removed or renamed, on which colcon fails.
  find build install -xtype l -delete 2> /dev/null || true
  # Release: the interfaces' generated C (message conversion, typesupport) is otherwise -O0.
  quiet colcon env AMENT_PREFIX_PATH="$venv" CMAKE_PREFIX_PATH="$venv" \
    colcon build --symlink-install --paths . arm_kinematics_interfaces \
    --cmake-args -DCMAKE_BUILD_TYPE=Release
  [ -f "$exe" ] || die "colcon build did not install $exe"
  echo "$build_key" > "$stamps/build"
fi

# (e) The shim, so that after `. .venv/bin/activate` one can type arm-kinematics.
shim="$venv/bin/arm-kinematics"
shim_text="#!/usr/bin/env bash
# Generated by tools/bootstrap.sh (not committed): arm-kinematics with tools/env.sh applied.
. $(printf '%q' "$repo/tools/env.sh")
exec $(printf '%q' "$repo/$exe") \"\$@\""
if [ ! -x "$shim" ] || [ "$(cat "$shim")" != "$shim_text" ]; then
  printf '%s\n' "$shim_text" > "$shim"
  chmod +x "$shim"
  say "wrote .venv/bin/arm-kinematics"
fi

# (f) Headless Chromium for the browser tests (test/test_browser.py), Debian's package: installed
# when missing, as root with apt-get; elsewhere those tests fail, naming it.
if ! command -v chromium > /dev/null; then
  debian_install chromium \
    || say "chromium not found: test/test_browser.py will fail (Debian: apt-get install chromium)"
fi

# Optional: the bench-only peers, pinned in requirements/bench.txt.
if [ "${1:-}" = bench ]; then
  bench_key="$(inputs_hash requirements/bench.txt requirements/lock.txt)-$(cat "$stamps/venv-id")"
  if ! stamp_ok bench "$bench_key"; then
    say "installing requirements/bench.txt into .venv"
    quiet bench_pip "$venv/bin/python" -m pip install -r requirements/bench.txt -c requirements/lock.txt
    echo "$bench_key" > "$stamps/bench"
  fi
fi
say "ready"
