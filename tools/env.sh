# shellcheck shell=bash
# The AV-GeN ROS 2 environment: the venv (which is the ROS prefix) plus the built workspace.
# Sourced by ./activate, by tools/bin/ros2 and by the Makefile; not meant to be run.
#   source tools/env.sh                 venv + workspace overlay (after `make setup`)
#   source tools/env.sh --no-workspace  venv only (used while building the workspace)

_avgen_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_avgen_venv="${AVGEN_VENV:-$_avgen_root/.venv}"

if [ ! -x "$_avgen_venv/bin/python" ]; then
  echo "avgen: no venv at $_avgen_venv; run 'make setup' first" >&2
  unset _avgen_root _avgen_venv
  return 1 2>/dev/null || exit 1
fi

_avgen_prepend() {  # _avgen_prepend VAR DIR: put DIR first in VAR unless already there
  local cur="${!1:-}"
  case ":$cur:" in
    *":$2:"*) ;;
    *) export "$1=$2${cur:+:$cur}" ;;
  esac
}

export VIRTUAL_ENV="$_avgen_venv"
_avgen_prepend PATH "$_avgen_venv/bin"
# The venv is the ROS prefix (ament index, CMake configs, libraries).
_avgen_prepend AMENT_PREFIX_PATH "$_avgen_venv"
_avgen_prepend CMAKE_PREFIX_PATH "$_avgen_venv"
# What the wheels' bootstrap .pth would compute on every interpreter start; setting it here
# (with the guard variable) saves a re-exec of each Python process.
_avgen_prepend LD_LIBRARY_PATH "$_avgen_venv/lib"
for _avgen_libs in "$_avgen_venv"/lib/python3.11/site-packages/ros_*.libs; do
  [ -d "$_avgen_libs" ] && _avgen_prepend LD_LIBRARY_PATH "$_avgen_libs"
done
export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export ROS_DISTRO="${ROS_DISTRO:-jazzy}"
export ROS_VERSION=2
export ROS_PYTHON_VERSION=3
# Discovery stays on this machine unless the user opens it on purpose: these wheels' Fast DDS has
# no DDS security, so anyone on the subnet with the same ROS_DOMAIN_ID could publish /avgen/action
# or call the reset service. Open it with ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (README: "Who can
# talk to the graph").
# ROS_LOCALHOST_ONLY (the deprecated switch) set either way is the user's choice too, and so is a
# Fast DDS profile of your own. With Fast DDS the default is tools/dds/localhost.xml (UDP on
# 127.0.0.1, no shared memory: why in that file), other middlewares get LOCALHOST.
if [ -z "${ROS_AUTOMATIC_DISCOVERY_RANGE:-}" ] && [ -z "${ROS_LOCALHOST_ONLY:-}" ]; then
  case "$RMW_IMPLEMENTATION" in
    rmw_fastrtps_cpp | rmw_fastrtps_dynamic_cpp)
      if [ -z "${FASTRTPS_DEFAULT_PROFILES_FILE:-}" ] && [ -z "${FASTDDS_DEFAULT_PROFILES_FILE:-}" ]; then
        export ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT
        export FASTRTPS_DEFAULT_PROFILES_FILE="$_avgen_root/tools/dds/localhost.xml"
      else
        export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
      fi
      ;;
    *) export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ;;
  esac
fi
# The workspace's own `ros2` command and its helper modules. Appended, never prepended: a real
# ros2cli anywhere on PATH always wins.
_avgen_prepend PYTHONPATH "$_avgen_root/tools"
case ":$PATH:" in
  *":$_avgen_root/tools/bin:"*) ;;
  *) export PATH="$PATH:$_avgen_root/tools/bin" ;;
esac

if [ "${1:-}" != "--no-workspace" ]; then
  if [ -f "$_avgen_root/install/local_setup.bash" ]; then
    # colcon's scripts are not written for `set -u`.
    case $- in *u*) _avgen_u=1; set +u ;; *) _avgen_u= ;; esac
    # shellcheck disable=SC1091
    COLCON_CURRENT_PREFIX="$_avgen_root/install" source "$_avgen_root/install/local_setup.bash"
    [ -n "$_avgen_u" ] && set -u
    unset _avgen_u
  else
    echo "avgen: workspace not built ($_avgen_root/install missing); run 'make setup'" >&2
  fi
fi
export AVGEN_ROOT="$_avgen_root"
export AVGEN_ENV_SOURCED=1
unset _avgen_root _avgen_venv _avgen_libs
unset -f _avgen_prepend
