# bench tune fgr: the parameters the thesis varied for FGR (Lef 2019, §3.2.4-3.2.5: tau_d, tau, d_f,
# delta, max iterations; r = 5 d_dist and d = 11 are fixed there), in two stages: features and
# correspondences first, then the optimisation with the first stage's best values. Each stage also
# runs its start point (the configured parameters, configs/estimators/fgr.yaml, then the first
# stage's best), so the best is never worse on the tuning scenes. §3.2.4-3.2.5 give no values and
# our copy of the text ends before §4.2 (FGR's results); these are ours, around the configured ones.
# 14 grid points a part (6, then 8; the configured values are grid values). Measured: 15 conrod
# scenes (binsim generate --object conrod --scenes 15 --seed 0), 2 workers on 2 cores: see
# docs/evaluate.md ("bench tune").
objective: total                 # top1, total (Hungarian), greedy, ar_mssd
stages:
  - name: features
    defaults:
      voxel_size: [0.05, 0.06, 0.07]      # tau_d, x diameter (0.04 costs 3x the time of 0.05)
      tuple_scale: [0.9, 0.95]            # tau
  - name: optimisation
    defaults:
      division_factor: [1.4, 2.0]         # d_f
      distance_threshold: [0.5, 1.0]      # delta, x voxel
      iteration_number: [32, 64]          # max iterations
