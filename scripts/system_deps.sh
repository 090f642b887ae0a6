#!/usr/bin/env bash
# Headless Blender renders through Mesa's software EGL. Install it where it is missing and we
# may (root with apt-get); otherwise say what to install. Idempotent and quiet when present.
set -euo pipefail
if ldconfig -p 2>/dev/null | grep -q 'libEGL_mesa.so' && ldconfig -p | grep -q 'libEGL.so.1'; then
  exit 0
fi
pkgs="libegl1 libegl-mesa0 libgl1-mesa-dri"
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  echo "installing Mesa's software EGL for headless rendering: $pkgs" >&2
  apt-get update -qq >&2 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $pkgs >&2
else
  echo "warning: headless renders need Mesa's EGL; install: $pkgs" >&2
fi
