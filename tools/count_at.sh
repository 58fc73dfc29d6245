#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# tools/count_at.sh COMMIT [BENCH_DEFS] -- `make count` for the library at COMMIT.
#
# Checks COMMIT out into a temporary git worktree, puts this checkout's bench there
# (firmware/bench and the Makefile of BENCH_REV, default 0fadff9: the last bench that builds
# against the library before the qp_online setting), runs `make count BENCH_DEFS=...` and removes
# the worktree. The rows of the lever table in docs/controller.md come from it, e.g.
#   tools/count_at.sh 1e03bee
#   tools/count_at.sh aa26532 -DBENCH_QP_ITERATIONS=47
# Needs what `make count` needs (arm-none-eabi-gcc, qemu-system-arm; installed on demand).
set -euo pipefail

if [ "$#" -lt 1 ] || [ "$1" = -h ] || [ "$1" = --help ]; then
    sed -n '3,11p' "$0" | sed 's/^# \{0,1\}//'
    exit 2
fi
command -v git >/dev/null 2>&1 || { echo "count_at: needs git (a checkout with history)" >&2; exit 1; }
commit=$1
defs=${2:-}
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bench_rev=${BENCH_REV:-0fadff9}
wt=$(mktemp -d "${TMPDIR:-/tmp}/tbm-count-XXXXXX")
trap 'git -C "$root" worktree remove --force "$wt" >/dev/null 2>&1 || rm -rf "$wt"' EXIT

git -C "$root" worktree add --detach "$wt" "$commit" >/dev/null
git -C "$wt" checkout "$bench_rev" -- firmware/bench Makefile
mkdir -p "$wt/build"
[ -d "$root/build/third_party" ] && cp -r "$root/build/third_party" "$wt/build/"
echo "count_at: library at $(git -C "$root" log --format='%h %s' -1 "$commit" | head -c 80)"
echo "count_at: bench of $bench_rev, BENCH_DEFS='$defs'"
make -C "$wt" -s count BENCH_DEFS="$defs" 2>&1 | grep -v '^qemu-system-arm '
