#!/usr/bin/env bash
# Run the whole test suite under another Blender: PyPI's `bpy==VERSION` in an environment of its
# own. Not part of CI (.ci/run tests 5.0.1 only): each bpy is a ~400 MB download. Run it before a
# release for each row of the README's table of Blender versions.
#
#   ./scripts/test_blender_version.sh 4.5.17 [pytest args]    # Python 3.11: .venv-blender-4.5.17
#   ./scripts/test_blender_version.sh 5.2.3  [pytest args]    # Python 3.13 (see below)
#
# The environment is requirements.txt with bpy==VERSION; for bpy 5.1 and later (Python 3.13)
# numpy is the one bpy pins (2.x) instead of requirements.txt's 1.26. The extension tests build
# every platform's zip here (SIMPLEX_ALL_PLATFORMS=1: the other platforms' wheels, ~190 MB, are
# fetched once into ./wheels; SKIP_ALL_PLATFORMS=1 skips fetching them).
#
# bpy 4.2-5.0 need Python 3.11 (this machine's python3, or PYTHON). bpy 5.1 and later need
# Python 3.13: a python3.13 that runs (or PYTHON313) is used as is; otherwise (Debian 12 has
# none) the tests run in a Debian trixie root made once by debootstrap (BL_ROOT, default
# /work/bl-roots/trixie; about 2 minutes, 300 MB; needs root and Debian's package archive).
# The wheels are downloaded on the host (pip download --python-version 3.13) and installed
# offline inside, so pip in the root needs neither network nor the host's certificates. The
# repo (and ../shared beside it, read-only) is bind-mounted into the root at the same path.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
[ $# -ge 1 ] || { echo "usage: $0 BPY_VERSION [pytest args]" >&2; exit 2; }
version="$1"; shift
IFS=. read -r major minor _ <<<"$version"
if [ "$major" -gt 5 ] || { [ "$major" -eq 5 ] && [ "$minor" -ge 1 ]; }; then pyver=3.13; else pyver=3.11; fi

reqs="$(mktemp)"
trap 'rm -f "$reqs"' EXIT
# Python 3.11: requirements.txt's numpy (1.26, what Blender 4.2-5.0 ship); 3.13: what bpy pins (2.x)
if [ "$pyver" = 3.11 ]; then drop='^bpy=='; else drop='^bpy==\|^numpy=='; fi
grep -v "$drop" "$here/requirements.txt" > "$reqs"
echo "bpy==$version" >> "$reqs"
want="$(sha256sum "$reqs" | cut -d' ' -f1)"

# the other platforms' wheels for the extension tests, fetched on the host (which has bpy 5.0.1)
if [ -z "${SKIP_ALL_PLATFORMS:-}" ]; then
  host_py="$("$here/scripts/bootstrap.sh" | tail -n 1)"
  OUT_DIR="$(mktemp -d)" PYTHON="$host_py" "$here/scripts/build_extension.sh" > /dev/null
fi
export SIMPLEX_ALL_PLATFORMS=1

run_in_venv() {  # $1: python to make the venv with; the rest go to pytest
  local venv="$here/.venv-blender-$version"
  if [ ! -x "$venv/bin/python" ]; then "$1" -m venv "$venv"; fi
  shift
  if [ "$(cat "$venv/.requirements.sha" 2>/dev/null)" != "$want" ]; then
    "$venv/bin/python" -m pip install --quiet -r "$reqs"
    echo "$want" > "$venv/.requirements.sha"
  fi
  "$here/scripts/system_deps.sh"
  cd "$here"
  export BLENDER_USER_RESOURCES="$(mktemp -d)"
  trap 'rm -rf "$BLENDER_USER_RESOURCES" "$reqs"' EXIT
  "$venv/bin/python" -c "import bpy, numpy, scipy, sys; print('bpy', bpy.app.version_string, 'python', sys.version.split()[0], 'numpy', numpy.__version__, 'scipy', scipy.__version__)"
  "$venv/bin/python" -m pytest -p no:cacheprovider "$@"
}

if [ "$pyver" = 3.11 ]; then
  run_in_venv "${PYTHON:-python3}" "$@"
  exit $?
fi
py313="${PYTHON313:-python3.13}"
if "$py313" -c 'import ensurepip, sys; assert sys.version_info[:2] == (3, 13)' 2> /dev/null; then
  run_in_venv "$py313" "$@"
  exit $?
fi

# ---- Python 3.13 from a Debian trixie root
[ "$(id -u)" = 0 ] || { echo "the Python 3.13 root needs root (debootstrap, chroot, mount)" >&2; exit 2; }
root="${BL_ROOT:-/work/bl-roots/trixie}"
if [ ! -x "$root/usr/bin/python3.13" ]; then
  command -v debootstrap > /dev/null || { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq debootstrap; }
  # the Debian mirror this machine's apt uses
  mirror="$(sed -n 's/^URIs: *\(\S*\).*/\1/p' /etc/apt/sources.list.d/*.sources 2>/dev/null | grep -v security | head -n 1)"
  [ -n "$mirror" ] || mirror="$(sed -n 's/^deb \(\[[^]]*\] \)\?\(\S*\).*/\2/p' /etc/apt/sources.list 2>/dev/null | grep -v security | head -n 1)"
  mirror="${mirror:-http://deb.debian.org/debian}"
  # Python, and the X/EGL libraries bpy loads (Mesa's software EGL for the render tests)
  pkgs=python3.13,python3.13-venv,libgomp1,libx11-6,libxrender1,libxxf86vm1,libxfixes3,libxi6,libxkbcommon0
  pkgs="$pkgs,libsm6,libgl1,libegl1,libegl-mesa0,libgl1-mesa-dri,libgles2,libwayland-client0"
  mkdir -p "$root"
  debootstrap --variant=minbase --include="$pkgs" trixie "$root" "$mirror" >&2
fi

# wheels for Python 3.13, downloaded on the host, installed offline in the root
wheels="/opt/wheels-bpy-$version"
venv="/opt/venv-bpy-$version"
if [ "$(cat "$root$venv/.requirements.sha" 2>/dev/null)" != "$want" ]; then
  mkdir -p "$root$wheels"
  cp "$reqs" "$root$wheels/requirements.txt"
  "${PYTHON:-python3}" -m pip download --quiet --only-binary=:all: --python-version 3.13 \
    --platform manylinux_2_17_x86_64 --platform manylinux_2_28_x86_64 --platform manylinux_2_34_x86_64 \
    --dest "$root$wheels" -r "$reqs"
fi

shared="$(dirname "$here")/shared"
mounts=()
cleanup() {
  for ((i = ${#mounts[@]} - 1; i >= 0; i--)); do umount "${mounts[i]}" || umount -l "${mounts[i]}" || true; done
  rm -f "$reqs"
}
trap cleanup EXIT
bind() {  # $1 host path, $2 path in the root, $3 "ro" for read-only
  mkdir -p "$2"
  mountpoint -q "$2" && return 0
  mount --bind "$1" "$2"
  mounts+=("$2")
  if [ "${3:-}" = ro ]; then mount -o remount,bind,ro "$2"; fi
}
mountpoint -q "$root/proc" || { mount -t proc proc "$root/proc"; mounts+=("$root/proc"); }
bind /dev "$root/dev"
bind "$here" "$root$here"
if [ -d "$shared" ]; then bind "$shared" "$root$shared" ro; fi

keep=(PATH=/usr/local/bin:/usr/bin:/bin HOME=/root LANG=C.UTF-8 SIMPLEX_ALL_PLATFORMS=1)
for v in OPENBLAS_CORETYPE OPENBLAS_L2_SIZE CI; do
  if [ -n "${!v:-}" ]; then keep+=("$v=${!v}"); fi
done
chroot "$root" /usr/bin/env -i "${keep[@]}" /bin/bash -s -- "$here" "$venv" "$wheels" "$want" "$@" <<'SH'
set -euo pipefail
here="$1"; venv="$2"; wheels="$3"; want="$4"; shift 4
if [ "$(cat "$venv/.requirements.sha" 2>/dev/null)" != "$want" ]; then
  rm -rf "$venv"
  python3.13 -m venv "$venv"
  "$venv/bin/python" -m pip install --quiet --no-index --find-links "$wheels" -r "$wheels/requirements.txt"
  echo "$want" > "$venv/.requirements.sha"
fi
cd "$here"
export BLENDER_USER_RESOURCES="$(mktemp -d)"
"$venv/bin/python" -c "import bpy, numpy, scipy, sys; print('bpy', bpy.app.version_string, 'python', sys.version.split()[0], 'numpy', numpy.__version__, 'scipy', scipy.__version__)"
status=0
"$venv/bin/python" -m pytest -p no:cacheprovider "$@" < /dev/null || status=$?
rm -rf "$BLENDER_USER_RESOURCES"
exit $status
SH
