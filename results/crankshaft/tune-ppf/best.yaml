# bench tune ppf: the best parameters for crankshaft by total recall on scenes 0..14 (15 scenes), grid configs/tune/ppf.yaml.
# Use: bench run ppf --params best.yaml
defaults: {sampling_rate: 0.05, n_angles: 30, scene_ref_interval: 5, max_reference_points: 4000,
  cluster_translation: 5.0, cluster_rotation_deg: 15.0, n_poses: 15, diameter_pairing: true,
  neighbour_bins: true, vote_flags: true, icp: false, rescore: true, filter: false,
  filter_threshold_mm: 10.0, symmetric_clustering: true, suppress_duplicates: true,
  normal_radius: 0.5, normal_max_nn: 30, icp_iterations: 10, icp_distance: 1.0, scene_voxel: 0.33,
  seed: 0}
parts:
  crankshaft: {sampling_rate: 0.04, n_angles: 45, cluster_translation: 2.0, rescore: false}
icp:
  defaults: {icp: true}
  parts:
    crankshaft: {rescore: true, filter_threshold_mm: 5.0}
