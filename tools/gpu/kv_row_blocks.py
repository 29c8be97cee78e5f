"""How DELTA's fused step depends on the row blocking of its keys/values product (a diagnostic).

``python tools/gpu/kv_row_blocks.py [--map 26x16] [--batch 24576] [--blocks 1 16 64] [--repeats 10]``
times forward + backward (mean-square loss) of the fused ``DeltaEncoder`` on random inputs for every
``deltaloco.models.delta.KV_ROW_BLOCKS`` value given (1: the unblocked product, four reductions over all
``B*K`` rows in its weight gradient), in float32 and with TF32 matrix products, in that order and then
once more (the repeat shows the noise). The function is the same for every value (tests/models).
"""

from __future__ import annotations

import argparse
import time

import torch

import deltaloco.models.delta as delta
from deltaloco.config import compose
from deltaloco.models.common import instantiate_encoder
from deltaloco.obs_layout import MapSpec


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--map", default="26x16", metavar="RxC")
    ap.add_argument("--batch", type=int, default=24_576)
    ap.add_argument("--blocks", type=int, nargs="+", default=[1, 16, 64])
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--device", default="cuda")
    args = ap.parse_args()
    device, spec = torch.device(args.device), MapSpec.parse(args.map)
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    torch.manual_seed(0)
    proprio = torch.randn(args.batch, 48, device=device)
    elevation_map = 0.1 * torch.randn(args.batch, *spec.shape, device=device)
    for precision in ("highest", "high"):
        torch.set_float32_matmul_precision(precision)
        enc = instantiate_encoder(compose(["encoder=delta", "encoder.sampler=fused"]).encoder, spec).to(
            device
        )

        def step(enc: torch.nn.Module = enc) -> None:
            enc.zero_grad(set_to_none=True)
            enc(proprio, elevation_map).square().mean().backward()

        for blocks in [*args.blocks, *args.blocks]:
            delta.KV_ROW_BLOCKS = blocks
            for _ in range(3):
                step()
            sync()
            start = time.perf_counter()
            for _ in range(args.repeats):
                step()
            sync()
            dt = (time.perf_counter() - start) / args.repeats
            print(
                f"{precision} KV_ROW_BLOCKS={blocks}: {dt * 1e3:.2f} ms/step, {args.batch / dt:,.0f} samples/s"
            )


if __name__ == "__main__":
    main()
