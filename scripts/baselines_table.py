"""Classical baselines on preset `paper` and its stress cases (campaign ``classical-stress``); prints the
campaign's Markdown table and writes it with its CSV (every column, the mean arrival angle included)
and heat map to ``--out``.

Usage: .venv/bin/python scripts/baselines_table.py [--episodes 5000] [--seed 0] [--out campaigns/classical-stress]

The same as ``asteroid-gnc campaign classical-stress [--episodes N]``, with a seed of choice; the cells
already stored in ``--out`` are read back, not flown again.
"""

import argparse
import dataclasses
import os

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")

import asteroid_gnc  # noqa: E402

asteroid_gnc.enable_x64()
from asteroid_gnc.campaign import load_campaign, markdown_table, plot_heatmap, run_campaign, write_tables  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description="classical guidance laws on preset paper and its stress cases")
    ap.add_argument("--episodes", type=int, default=5000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=os.path.join("campaigns", "classical-stress"))
    ap.add_argument("--quiet", action="store_true", help="no progress bars")
    a = ap.parse_args(argv)
    c = dataclasses.replace(load_campaign("classical-stress", episodes=a.episodes), seed=a.seed)
    records = run_campaign(c, a.out, progress=not a.quiet, log=lambda s: None if a.quiet else print(s, flush=True))
    write_tables(c, records, a.out)
    plot_heatmap(c, records, os.path.join(a.out, "heatmap.png"))
    print(markdown_table(c, records))


if __name__ == "__main__":
    main()
