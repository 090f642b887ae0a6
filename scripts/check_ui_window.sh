#!/usr/bin/env bash
# Measure Joint in a real Blender window: the modal operator Add / Edit Joint start from their
# dialog's OK, its progress, Esc, and the range the panel shows (scripts/check_ui_window.py says
# each check). Not part of CI: it needs root and a Debian root with Blender, and takes minutes.
#
#   sudo ./scripts/check_ui_window.sh [OUT_DIR] [hand]     # OUT_DIR default /tmp/simplex_ui_check
#
# What it needs: root (debootstrap, chroot, mount) and Debian's package archive. The first run
# makes a Debian trixie root (BL_ROOT, default /work/bl-roots/ui; debootstrap --variant=minbase,
# then apt-get install blender (4.3.2) xvfb xauth python3-scipy python3-trimesh x11-apps
# imagemagick: about 4 minutes and 2 GB). It never touches test_blender_version.sh's root.
# Each run then takes about 1 minute on 2 busy cores (software GL: a redraw takes about a
# second, so the tick rates say nothing about a desktop), `hand` half a minute more (one finger
# joint of ../shared/data/closed/hand_surface.off).
#
# Blender runs under Xvfb (1600x1000) with --factory-startup --enable-event-simulate (real input
# is ignored; the script simulates Return and Esc). The repo (and ../shared, read-only) and
# OUT_DIR are bind-mounted into the root at the same paths. OUT_DIR gets result.json (every
# check, pass or fail, and Blender's version), blender.log and screenshots (xwd of the root
# window): dialog_*.png, measuring.png (the status bar's progress mid-measure), measured.png.
# Exit code 0 only if every check passed.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="$(realpath -m "${1:-/tmp/simplex_ui_check}")"
extra="${2:-}"
[ "$(id -u)" = 0 ] || { echo "needs root (debootstrap, chroot, mount)" >&2; exit 2; }
root="${BL_ROOT:-/work/bl-roots/ui}"
pkgs="blender xvfb xauth python3-scipy python3-trimesh x11-apps imagemagick"

mounts=()
cleanup() {
  for ((i = ${#mounts[@]} - 1; i >= 0; i--)); do umount "${mounts[i]}" || umount -l "${mounts[i]}" || true; done
}
trap cleanup EXIT
bind() {  # $1 host path, $2 path in the root, $3 "ro" for read-only
  mkdir -p "$2"
  mountpoint -q "$2" && return 0
  mount --bind "$1" "$2"
  mounts+=("$2")
  if [ "${3:-}" = ro ]; then mount -o remount,bind,ro "$2"; fi
}
mount_sys() {
  mountpoint -q "$root/proc" || { mount -t proc proc "$root/proc"; mounts+=("$root/proc"); }
  bind /dev "$root/dev"
}

if [ ! -x "$root/usr/bin/blender" ]; then
  if [ ! -x "$root/usr/bin/apt-get" ]; then
    command -v debootstrap > /dev/null || { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq debootstrap; }
    mirror="$(sed -n 's/^URIs: *\(\S*\).*/\1/p' /etc/apt/sources.list.d/*.sources 2>/dev/null | grep -v security | head -n 1)"
    [ -n "$mirror" ] || mirror="$(sed -n 's/^deb \(\[[^]]*\] \)\?\(\S*\).*/\2/p' /etc/apt/sources.list 2>/dev/null | grep -v security | head -n 1)"
    mirror="${mirror:-http://deb.debian.org/debian}"
    mkdir -p "$root"
    debootstrap --variant=minbase trixie "$root" "$mirror" >&2
  fi
  mount_sys
  chroot "$root" /usr/bin/env -i PATH=/usr/sbin:/usr/bin:/sbin:/bin DEBIAN_FRONTEND=noninteractive /bin/bash -c \
    "apt-get update -qq && apt-get install -y -qq --no-install-recommends $pkgs" >&2
fi
mount_sys
mkdir -p "$out"
rm -f "$out/result.json"
bind "$here" "$root$here"
shared="$(dirname "$here")/shared"
if [ -d "$shared" ]; then bind "$shared" "$root$shared" ro; fi
bind "$out" "$root$out"

status=0
chroot "$root" /usr/bin/env -i PATH=/usr/bin:/bin HOME=/root LANG=C.UTF-8 \
  BLENDER_USER_RESOURCES="/tmp/simplex-ui-user" \
  timeout 900 xvfb-run -a -s '-screen 0 1600x1000x24' \
  blender --factory-startup --enable-event-simulate --python "$here/scripts/check_ui_window.py" -- "$out" $extra \
  > "$out/blender.log" 2>&1 || status=$?
grep '^\[ui-check' "$out/blender.log" || true
if [ ! -f "$out/result.json" ]; then
  echo "no result.json (Blender exited with $status); see $out/blender.log" >&2
  exit 1
fi
python3 -c 'import json, sys; sys.exit(0 if json.load(open(sys.argv[1]))["ok"] else 1)' "$out/result.json"
