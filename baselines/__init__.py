"""Reference back-ends the linear method is compared against.

- `baselines.gtsam_backends`: registers the GTSAM methods (`gtsam-lm`, `gtsam-gn`,
  `gtsam-dogleg`, `gtsam-gnc`, `gtsam-lm-huber`, `gtsam-lm-cauchy`, `lago`, `lago+lm`,
  `fastsync`, `linear+lm`); the pieces live in `gtsam_graph` (factor-graph construction),
  `gtsam_optim` (LM, GN, Dogleg, robust kernels), `gtsam_gnc`, `lago` and `fastsync`.
- `baselines.ekf`: the hand-written delayed-state EKF.

Nothing is imported here: `linslam.methods` imports each provider module on first use, so a
back-end's dependencies are only loaded when it is asked for.
"""
