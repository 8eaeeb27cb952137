"""`linslam generate KIND --n N --seed S ... -o PREFIX`: write a synthetic graph and its truth."""

from __future__ import annotations

import argparse

from linslam.cli._common import output_path


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("generate", help="generate a synthetic pose graph with ground truth")
    p.add_argument("kind", help="manhattan | intel | resimulate:intel | resimulate:manhattan")
    p.add_argument("--n", type=int, help="number of poses (default: the kind's own)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--noise-t", type=float, help="translation noise sigma, metres")
    p.add_argument("--noise-r", type=float, help="rotation noise sigma, radians")
    p.add_argument("--noise-t-y", type=float, help="lateral translation sigma (default: --noise-t)")
    p.add_argument("--noise-dof", type=float, help="Student-t degrees of freedom (heavy tails)")
    p.add_argument("--noise-spread", type=float,
                   help="per-edge sigma spread s >= 1: each edge's own covariance (default 1)")
    p.add_argument("--gps-every", type=int, help="a GPS fix every K poses")
    p.add_argument("--gps-sigma", type=float, help="GPS error sigma, metres")
    p.add_argument("--gps-error", choices=("white", "gauss-markov"),
                   help="GPS error model (default white; gauss-markov adds a correlated bias)")
    p.add_argument("--gps-bias-sigma", type=float,
                   help="Gauss-Markov bias sigma per axis, metres (default 2)")
    p.add_argument("--gps-tau", type=float,
                   help="Gauss-Markov time constant, seconds (default 60)")
    p.add_argument("--outliers", type=float, help="ratio of false loop closures")
    p.add_argument("--outlier-policy", help="random | local | group | local-group")
    p.add_argument("-o", "--output", type=output_path, required=True, metavar="PREFIX",
                   help="writes PREFIX.g2o, PREFIX.truth.csv, PREFIX.labels.csv[, PREFIX.gps.csv]")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from datasets.generate import config_from_cli, generate, write_outputs

    config = config_from_cli(
        kind=args.kind, n=args.n, seed=args.seed, noise_t=args.noise_t, noise_r=args.noise_r,
        noise_t_y=args.noise_t_y, noise_dof=args.noise_dof, noise_spread=args.noise_spread,
        gps_every=args.gps_every, gps_sigma=args.gps_sigma, gps_error=args.gps_error,
        gps_bias_sigma=args.gps_bias_sigma, gps_tau=args.gps_tau, outliers=args.outliers,
        outlier_policy=args.outlier_policy,
    )
    graph = generate(config)
    for path in write_outputs(args.output, graph).values():
        print(path)
    return 0
