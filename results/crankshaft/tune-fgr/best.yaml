# bench tune fgr: the best parameters for crankshaft by total recall on scenes 0..14 (15 scenes), grid configs/tune/fgr.yaml.
# Use: bench run fgr --params best.yaml
defaults: {voxel_size: 0.05, normal_radius: 2.0, normal_max_nn: 30, fpfh_radius: 5.0,
  fpfh_max_nn: 100, mutual_filter: true, division_factor: 1.4, distance_threshold: 1.0,
  iteration_number: 64, tuple_scale: 0.95, maximum_tuple_count: 1000, seed: 0}
parts:
  crankshaft: {voxel_size: 0.06, tuple_scale: 0.9}
