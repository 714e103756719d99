#!/usr/bin/env bash
# Re-cut the GPU bundle (../shared/tools/gpu-bundle: .gpu/p1..p3, ~40 MiB each) into parts small
# enough to travel beside this checkout: a device call carries at most 64 MiB, the tracked tree
# included, and with the corpus base's checkpoint pair (27 MB) the tree is about 36 MB.
#
#   bash benchmarks/gpu_parts.sh [N]      N parts (default: the fewest that fit) under .gpu/q1 .. .gpu/qN
#
# Then one device call per part, back to back on the same warm machine:
#   carry [".gpu/qK"]   command: bash .gpu/qK/recv.sh          (K = 1 .. N-1)
#   carry [".gpu/qN"]   command: source .gpu/qN/setup.sh && ...  (joins the parts, then the bundle's setup)
set -euo pipefail
cd "$(dirname "$0")/.."
for k in 1 2 3; do
  [ -f ".gpu/p$k/bundle.part.$((k - 1))" ] || { echo "gpu_parts.sh: .gpu/p$k/bundle.part.$((k - 1)) missing: run ../shared/tools/gpu-bundle first" >&2; exit 2; }
done
tree_mb=$(( ($(git ls-files -z | xargs -0 stat -c %s | awk '{s += $1} END {print s}') + 1048575) / 1048576 ))
room_mb=$(( 62 - tree_mb ))  # 64 MiB a call, less the tree and a little slack
[ "$room_mb" -ge 8 ] || { echo "gpu_parts.sh: the tracked tree is ${tree_mb} MiB: no room beside it for a part" >&2; exit 2; }
whole=$(mktemp)
trap 'rm -f "$whole"' EXIT
cat .gpu/p1/bundle.part.0 .gpu/p2/bundle.part.1 .gpu/p3/bundle.part.2 > "$whole"
size_mb=$(( ($(stat -c %s "$whole") + 1048575) / 1048576 ))
n=${1:-$(( (size_mb + room_mb - 1) / room_mb ))}
chunk=$(( ($(stat -c %s "$whole") + n - 1) / n ))
[ $(( (chunk + 1048575) / 1048576 )) -le "$room_mb" ] || { echo "gpu_parts.sh: $n parts of $((chunk / 1048576)) MiB do not fit beside a ${tree_mb} MiB tree" >&2; exit 2; }
rm -rf .gpu/q*
for k in $(seq 1 "$n"); do
  mkdir -p ".gpu/q$k"
  dd if="$whole" of=".gpu/q$k/bundle.q.$k" bs="$chunk" skip=$((k - 1)) count=1 status=none
  printf '#!/bin/bash\nmkdir -p /root/gpu-bundle && cp "$(dirname "$0")"/bundle.q.* /root/gpu-bundle/\n' > ".gpu/q$k/recv.sh"
done
# The last part joins them into the bundle's first part (the other two empty: its setup cats all three).
cp .gpu/p3/setup.sh ".gpu/q$n/bundle_setup.sh"
cat > ".gpu/q$n/setup.sh" <<EOF
# source me on the GPU machine, after the recv.sh of parts 1 .. $((n - 1))
_b=/root/gpu-bundle
mkdir -p \$_b && cp "\$(dirname "\${BASH_SOURCE[0]}")"/bundle.q.$n \$_b/
if [ ! -f /tmp/site/warp/bin/warp.so ]; then
  cat \$(ls \$_b/bundle.q.* | sort -t. -k3 -n) > \$_b/bundle.part.0 && : > \$_b/bundle.part.1 && : > \$_b/bundle.part.2
fi
source "\$(dirname "\${BASH_SOURCE[0]}")"/bundle_setup.sh
EOF
echo "gpu_parts.sh: $n parts of $((chunk / 1048576)) MiB beside a ${tree_mb} MiB tree: .gpu/q1 .. .gpu/q$n"
