#!/usr/bin/env bash
# ../shared/gpu/stage.sh leaves warp's CPU JIT (warp/bin/warp-clang.so) out of the GPU stack, but newton's
# SolverMuJoCo launches a CPU kernel while it builds the model (graph colouring of the collision shapes,
# warp.utils.graph_coloring_get_groups), so on the GPU machine training stops in the constructor with
#   AttributeError: 'NoneType' object has no attribute 'wp_compile_cpp'
# (seen 2026-12-19 on an NVIDIA H200). This builds a third carry, .gpu-c/ (~18 MiB, git-ignored): the
# library, xz-compressed, and add.sh, which puts it into /tmp/gpu-site after .gpu-b/install.sh.
#   bash tools/gpu/stage_clang.sh                 # here, once per warp version (~70 s on 2 cores)
#   run carry [".gpu-c"]: bash .gpu-c/add.sh && export PYTHONPATH=... && ...   (third call, at once)
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
lib=$(python3 -c "import os, warp; print(os.path.join(os.path.dirname(warp.__file__), 'bin', 'warp-clang.so'))")
[[ -f $lib ]] || { echo "stage_clang: $lib not found; pip install -e .[dev] first" >&2; exit 1; }
rm -rf .gpu-c && mkdir .gpu-c
xz -9 -T0 -c "$lib" > .gpu-c/warp-clang.so.xz
sha256sum "$lib" | cut -c1-64 > .gpu-c/SHA256
cat > .gpu-c/add.sh <<'ADD'
#!/usr/bin/env bash
# On the GPU machine, after bash .gpu-b/install.sh: warp's CPU JIT into /tmp/gpu-site (a second call returns at once).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
dest=/tmp/gpu-site/warp/bin/warp-clang.so
[[ -d /tmp/gpu-site/warp/bin ]] || { echo "add.sh: /tmp/gpu-site has no warp; run bash .gpu-b/install.sh first" >&2; exit 2; }
if [[ ! -f $dest ]]; then
  # python's lzma, as install.sh does: the GPU machine need not have the xz tool
  python3 -c "import lzma, shutil, sys; shutil.copyfileobj(lzma.open(sys.argv[1]), open(sys.argv[2], 'wb'), 1 << 24)" \
    "$here/warp-clang.so.xz" "$dest.tmp"
  [[ $(sha256sum "$dest.tmp" | cut -c1-64) == $(cat "$here/SHA256") ]] || { echo "add.sh: checksum mismatch" >&2; exit 3; }
  mv "$dest.tmp" "$dest"
fi
echo "gpu stack: warp CPU JIT added"
ADD
grep -qxF /.gpu-c/ .git/info/exclude 2>/dev/null || echo /.gpu-c/ >> .git/info/exclude
du -sh .gpu-c
