"""``python -m deltaloco.terrain preview --out DIR [--seed S] [overrides ...]``: write terrain PNGs."""

from __future__ import annotations

import argparse
from pathlib import Path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m deltaloco.terrain")
    sub = parser.add_subparsers(dest="command", required=True)
    prev = sub.add_parser(
        "preview", help="render every terrain type at stages 1/5/10, the courses and the grid"
    )
    prev.add_argument("--out", type=Path, required=True, help="output folder for the PNGs")
    prev.add_argument("--seed", type=int, default=None, help="terrain seed (default: the config's seed)")
    prev.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. terrain=fine")
    args = parser.parse_args(argv)

    from deltaloco.config import compose
    from deltaloco.terrain.preview import write_previews

    cfg = compose(args.overrides)
    seed = cfg.seed if args.seed is None else args.seed
    for path in write_previews(cfg.terrain, args.out, seed=seed):
        print(path)


if __name__ == "__main__":
    main()
