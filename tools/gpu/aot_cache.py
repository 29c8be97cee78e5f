"""Pre-compile, on a machine without a GPU, the CUDA kernels the GPU run will need (a warp kernel cache).

A fresh GPU machine otherwise spends minutes of lent time compiling mujoco_warp's and our kernels with
NVRTC. This loads every warp module the training step uses by stepping a small CPU env (module hashes
do not depend on the device), then compiles each loaded module ahead of time for ``--arch`` (90:
H100/H200) as both a CUBIN and a PTX, into ``--cache/<warp version>/`` laid out as warp's own kernel
cache, so that ``WARP_CACHE_PATH=<cache>`` on the GPU finds them ("(cached)" in warp's load lines).
Pack it for the GPU machine with ``tar --exclude='*.cu' -C <cache> -cJf .warp-aot/aot.tar.xz .``.

    python tools/gpu/aot_cache.py --cache .warp-aot [--arch 90] [overrides ...]
"""

from __future__ import annotations

import argparse
import os
import time


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--cache", required=True)
    p.add_argument("--arch", type=int, default=90)
    p.add_argument("overrides", nargs="*")
    args = p.parse_args()
    import torch
    import warp as wp

    from deltaloco.config import compose
    from deltaloco.envs import make_env

    cfg = compose(overrides=list(args.overrides))
    env = make_env(cfg, "cpu", num_envs=4)
    for _ in range(3):
        env.step(torch.zeros(4, 12))
    import warp._src.context as ctx

    # the runtime looks in $WARP_CACHE_PATH/<warp version>/ (the CPU run above used the usual cache)
    wp.config.kernel_cache_dir = os.path.join(os.path.abspath(args.cache), wp.__version__)

    t0 = time.time()
    done = 0
    for name, module in list(ctx.user_modules.items()):
        if not module.execs:
            continue
        for use_ptx, arch in ((False, args.arch), (True, ctx.runtime.default_ptx_arch)):
            try:
                wp.compile_aot_module(module, arch=arch, use_ptx=use_ptx)
            except Exception as err:  # noqa: BLE001
                print(f"skip {name} ptx={use_ptx}: {err}")
        done += 1
        print(f"[{done}] {name} {time.time() - t0:.0f} s", flush=True)
    print(f"compiled {done} modules in {time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
