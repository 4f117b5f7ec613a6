# tools/env.sh: the one place for arm_kinematics' runtime environment. Source it, don't run it:
#   . tools/env.sh                                      (bash or zsh, from any directory)
#   ARM_KINEMATICS_REPO=/path/to/repo . /path/to/repo/tools/env.sh    (plain POSIX sh)
# It keeps DDS discovery on this host (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, or OFF if asked),
# defaults ROS_DOMAIN_ID=42, RMW_IMPLEMENTATION=rmw_fastrtps_cpp, ROS_LOG_DIR=<repo>/log/ros and
# OPENBLAS_NUM_THREADS=1 where unset, activates <repo>/.venv and sources
# <repo>/install/setup.sh when they exist.
# Make, tools/bootstrap.sh and the generated .venv/bin/arm-kinematics all source it.

# Find the repo from this file's own path (bash, zsh); plain sh cannot, so it needs
# ARM_KINEMATICS_REPO (the Makefile passes it) or a cwd at the repo root.
_ak_src=
if [ -n "${BASH_SOURCE:-}" ]; then
  _ak_src=$BASH_SOURCE
elif [ -n "${ZSH_VERSION:-}" ]; then
  eval '_ak_src=${(%):-%x}'
fi
if [ -n "$_ak_src" ]; then
  ARM_KINEMATICS_REPO=$(cd "$(dirname "$_ak_src")/.." && pwd)
elif [ -z "${ARM_KINEMATICS_REPO:-}" ] && [ -f tools/env.sh ]; then
  ARM_KINEMATICS_REPO=$(pwd)
fi
unset _ak_src
if [ -z "${ARM_KINEMATICS_REPO:-}" ] || [ ! -f "$ARM_KINEMATICS_REPO/tools/env.sh" ]; then
  echo "tools/env.sh: cannot find the repo; set ARM_KINEMATICS_REPO=<repo dir>" >&2
  return 1
fi
export ARM_KINEMATICS_REPO

# DDS stays on this machine. OFF (no discovery at all) is stricter and is kept; anything
# wider (SUBNET, SYSTEM_DEFAULT) is overridden, and so are static peers.
case "${ROS_AUTOMATIC_DISCOVERY_RANGE:-}" in
  LOCALHOST | OFF) ;;
  '') ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ;;
  *)
    echo "tools/env.sh: ROS_AUTOMATIC_DISCOVERY_RANGE=$ROS_AUTOMATIC_DISCOVERY_RANGE overridden to LOCALHOST" >&2
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
    ;;
esac
if [ -n "${ROS_STATIC_PEERS:-}" ]; then
  echo "tools/env.sh: ROS_STATIC_PEERS unset (discovery stays on localhost)" >&2
  unset ROS_STATIC_PEERS
fi
: "${ROS_DOMAIN_ID:=42}"
: "${RMW_IMPLEMENTATION:=rmw_fastrtps_cpp}"
: "${ROS_LOG_DIR:=$ARM_KINEMATICS_REPO/log/ros}"
export ROS_AUTOMATIC_DISCOVERY_RANGE ROS_DOMAIN_ID RMW_IMPLEMENTATION ROS_LOG_DIR

# numpy's OpenBLAS: one thread per process unless set. The nodes, the CLI and the suite's
# workers are processes beside each other, and OpenBLAS's threads spin while they wait: on a
# 2-core machine they cost 2.5 times the CPU of a one-threaded rigid-body fit. Set it to the
# number of cores for one long offline fit on a big machine.
: "${OPENBLAS_NUM_THREADS:=1}"
export OPENBLAS_NUM_THREADS

# The wheels' ros_wheels_bootstrapper.pth re-executes each Python once with LD_LIBRARY_PATH set,
# unless this guard is set; one inherited from another environment would skip that.
unset _ROS_WHEELS_BOOTSTRAP_COMPLETE

# Colcon's setup.sh reads unset variables: relax `set -u` while sourcing, restore it after.
case $- in *u*) _ak_nounset=1; set +u ;; *) _ak_nounset= ;; esac

if [ -x "$ARM_KINEMATICS_REPO/.venv/bin/python" ]; then
  if [ "${VIRTUAL_ENV:-}" != "$ARM_KINEMATICS_REPO/.venv" ]; then
    . "$ARM_KINEMATICS_REPO/.venv/bin/activate"
  fi
  # The wheels' own ament index lives in the venv prefix (like /opt/ros/jazzy).
  case ":${AMENT_PREFIX_PATH:-}:" in
    *":$VIRTUAL_ENV:"*) ;;
    *) export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
  esac
  if [ -f "$ARM_KINEMATICS_REPO/install/setup.sh" ]; then
    COLCON_CURRENT_PREFIX="$ARM_KINEMATICS_REPO/install"
    . "$ARM_KINEMATICS_REPO/install/setup.sh"
  fi
fi

if [ -n "$_ak_nounset" ]; then set -u; fi
unset _ak_nounset
