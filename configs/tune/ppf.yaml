# bench tune ppf: the thesis' two-stage PPF search (Lef 2019, §4.1). Stage 1 varies the voting and
# clustering parameters of table 4.1 (tau_d, n_angle, the scene reference interval, the clustering
# thresholds, the number of poses) without postprocessing; stage 2, from stage 1's best values,
# switches re-scoring and filtering on and off and varies the filter threshold, once without ICP
# (ppf) and once with it (ppf+icp), as table 4.2's two columns. Each stage also runs its start
# point: the configured parameters (configs/estimators/ppf.yaml), then stage 1's best, with what
# the stage fixes (a parameter with one value), so stage 1's start is without postprocessing too.
# Values: for every part, every entry of tables 4.1 and 4.2 over all four parts (the thesis' full
# grid is not published), but n_poses: the thesis' rule, 1.5 x the part's max_count (more poses
# never lower the Hungarian total recall); list more values to search it.
# 96 grid points a part (72, then 12 for each of ppf and ppf+icp; each configured start is a grid
# point). Cost, estimated (tau_d 0.04 takes about 3x the time of 0.05): about twice the earlier
# 57-point grid's, some 20 min on 2 idle cores, on conrod, brake disc and crankshaft; about 5x,
# some 2 h, on the pipe. See docs/evaluate.md ("bench tune").
objective: total
stages:
  - name: voting and clustering
    defaults:
      rescore: [false]                          # stage 1 is without postprocessing (thesis §4.1)
      filter: [false]
      sampling_rate: [0.04, 0.05, 0.07]         # tau_d (table 4.1)
      n_angles: [30, 45]                        # (table 4.1; its row is garbled in our copy: "30 / 45 30 45")
      scene_ref_interval: [5, 10]               # (table 4.1)
      cluster_translation: [2.0, 5.0]           # x d_dist (table 4.1)
      cluster_rotation_deg: [15.0, 30.0, 45.0]  # (table 4.1)
    parts:                                      # n_poses: 1.5 x the part's max_count (thesis §4.1, table 4.1)
      conrod: {n_poses: [45]}
      pipe: {n_poses: [45]}
      brake_disc: {n_poses: [23]}
      crankshaft: {n_poses: [15]}
  - name: postprocessing
    variants: [ppf, ppf+icp]
    defaults:
      rescore: [false, true]                    # (table 4.2)
      filter: [false, true]                     # (table 4.2)
      filter_threshold_mm: [5.0, 10.0, 15.0]    # (table 4.2)
