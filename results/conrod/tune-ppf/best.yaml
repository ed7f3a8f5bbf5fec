# bench tune ppf: the best parameters for conrod by total recall on scenes 0..14 (15 scenes), grid configs/tune/ppf.yaml.
# Use: bench run ppf --params best.yaml
defaults: {sampling_rate: 0.05, n_angles: 30, scene_ref_interval: 5, max_reference_points: 4000,
  cluster_translation: 5.0, cluster_rotation_deg: 15.0, n_poses: 15, diameter_pairing: true,
  neighbour_bins: true, vote_flags: true, icp: false, rescore: true, filter: false,
  filter_threshold_mm: 10.0, symmetric_clustering: true, suppress_duplicates: true,
  normal_radius: 0.5, normal_max_nn: 30, icp_iterations: 10, icp_distance: 1.0, scene_voxel: 0.33,
  seed: 0}
parts:
  conrod: {sampling_rate: 0.04, n_angles: 45, cluster_translation: 2.0, n_poses: 45,
    filter: true, filter_threshold_mm: 5.0}
icp:
  defaults: {icp: true}
  parts:
    conrod: {rescore: false, filter: false, filter_threshold_mm: 10.0}
