"""Reproduce the paper's two experiments: MP tables (CSV), Figs. 11-14 and the paper-vs-ripjax table.

    python experiments/reproduce_paper.py                 # into results/paper (replacing what is there)
    python experiments/reproduce_paper.py --out DIR

Runs in float64 (chosen here, at the entry point) and calls
:func:`ripjax.cli.reproduce.write_reproduction`, as ``ripjax reproduce`` does (the command also
writes ``run.json`` and ``params.toml`` beside the results).
"""

import argparse
import sys


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="results/paper", help="output folder (default: results/paper)")
    args = ap.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    from ripjax.cli.reproduce import write_reproduction

    summary = write_reproduction(args.out, progress=lambda msg: print(f"- {msg}", flush=True))
    agree = [c["agrees"] for c in summary["claims"] if c["agrees"] is not None]
    print(f"paper vs ripjax: {sum(agree)} of {len(agree)} checkable claims agree; see {args.out}/paper_vs_ripjax.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
