#!/usr/bin/env bash
# Make sure the libraries for off-screen OpenGL rendering (MuJoCo through EGL on Mesa llvmpipe) exist.
# Debian/Ubuntu packages: libegl1 libopengl0 libgl1-mesa-dri (EGL) and libosmesa6 (MUJOCO_GL=osmesa).
set -u
need=()
for pkg in libegl1 libopengl0 libgl1-mesa-dri; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
done
if [ "${MUJOCO_GL:-egl}" = "osmesa" ]; then
  dpkg -s libosmesa6 >/dev/null 2>&1 || need+=(libosmesa6)
fi
[ ${#need[@]} -eq 0 ] && exit 0
if ! command -v apt-get >/dev/null 2>&1; then
  echo "warning: cannot install ${need[*]} (no apt-get); install your system's EGL/Mesa packages by hand" >&2
  exit 0
fi
SUDO=""
[ "$(id -u)" -ne 0 ] && SUDO="sudo"
echo "installing off-screen GL packages: ${need[*]}"
$SUDO apt-get update -qq && $SUDO apt-get install -y -qq --no-install-recommends "${need[@]}"
