# PPF: binsim's own point pair features (evaluate/estimators/ppf.py), Drost et al. 2010 with
# Vidal et al. 2018's extensions and postprocessing, the method of Lef 2019 (§2.2-2.3, §3.2.2-3.2.3).
# Lengths are multiples of d_dist = sampling_rate x diam(M), diam(M) = the model's bounding-box
# diagonal (thesis eq. 2.6), unless a name says mm.
# Sources: "thesis table 4.1" / "thesis table 4.2" = Lef 2019's tables, read from the thesis text;
# "thesis §x" = its text; "Vidal" = Vidal et al. 2018 as the thesis quotes it (§2.3);
# "ours" = chosen here, with the reason.
defaults:
  sampling_rate: 0.05         # tau_d (thesis table 4.1 for conrod and brake disc; Drost's default, §2.2)
  n_angles: 30                # d_angle = 12 deg. Thesis table 4.1's n_angle row is garbled in our copy
                              # of the text ("30 / 45 30 45"); 30 is its first entry and Drost's default (§2.2.1)
  scene_ref_interval: 5       # every 5th subsampled scene point is a reference (thesis table 4.1)
  max_reference_points: 4000  # (ours) the interval grows so that no scene has more reference points: a
                              # small part in a large bin makes many d_dist cells (a 60 mm disk: 40k at
                              # interval 5, 65-126 s a scene). Never reached by the thesis' parts in
                              # binsim's default bin (at most 3532 on the conrod, 2591 pipe, 1461 brake disc)
  cluster_translation: 5.0    # x d_dist (thesis table 4.1, conrod)
  cluster_rotation_deg: 15.0  # (thesis table 4.1, conrod)
  n_poses: 15                 # 1.5 x the most parts in a bin (thesis §4.1); 15 = 1.5 x binsim's
                              # default max_count of 10 for a user's part (ours)
  diameter_pairing: true      # Vidal's extension 1 (thesis §2.3.2)
  neighbour_bins: true        # Vidal's extension 2 (thesis §2.3.3)
  vote_flags: true            # Vidal's extension 3 (thesis §2.3.4)
  icp: false                  # the ICP = False column of thesis table 4.2; ppf+icp uses the icp section
  rescore: true               # (thesis table 4.2, ICP = False, conrod)
  filter: false               # (thesis table 4.2, ICP = False, conrod)
  filter_threshold_mm: 10.0   # unused while filter is false (ours: the crankshaft's value of table 4.2)
  symmetric_clustering: true  # (ours) poses equal up to a symmetry of the part are one pose in clustering;
                              # the thesis' PCL clustering compares raw rotations
  suppress_duplicates: true   # (ours) after postprocessing, drop poses within the clustering thresholds of
                              # a better-scored one: ICP pulls neighbouring clusters onto one part
  normal_radius: 0.5          # scene normals from a radius of d_dist / 2 on the thinned scene (ours: the
  normal_max_nn: 30           # thesis takes the 5 nearest neighbours, §3.2.1, of its own scans; on binsim's
                              # thinned clouds that is noisy. A radius of 1 d_dist smoothed curved faces:
                              # conrod median rotation error 3.0 vs 1.5 deg, crankshaft 4.7 vs 1.6 deg)
  icp_iterations: 10          # point-to-point ICP iterations (ours: PCL's default, which the thesis used)
  icp_distance: 1.0           # largest ICP correspondence, x d_dist (ours)
  scene_voxel: 0.33           # the scene is first thinned on a plain voxel grid of d_dist / 3 (thesis §3.2.1
                              # brings scene and model to the same density first; the size is ours: about the
                              # density of binsim's 4096 model points, fine enough that a right pose's points
                              # find a scene point within re-scoring's d_dist / 2); normals, re-scoring and ICP use it
  seed: 0                     # unused: every step is deterministic
parts:                        # thesis table 4.1 and the ICP = False column of thesis table 4.2
  conrod: {n_poses: 45}       # the rest as the defaults
  brake_disc: {sampling_rate: 0.05, scene_ref_interval: 5, cluster_translation: 2.0, cluster_rotation_deg: 45.0,
               n_poses: 23, rescore: false, filter: true, filter_threshold_mm: 5.0}
  pipe: {sampling_rate: 0.07, scene_ref_interval: 5, cluster_translation: 5.0, cluster_rotation_deg: 45.0,
         n_poses: 45, rescore: true, filter: false}
  crankshaft: {sampling_rate: 0.04, scene_ref_interval: 10, cluster_translation: 2.0, cluster_rotation_deg: 30.0,
               n_poses: 15, rescore: true, filter: true, filter_threshold_mm: 10.0}
icp:                          # ppf+icp: the ICP = True column of thesis table 4.2
  defaults: {icp: true}
  parts:
    conrod: {rescore: true, filter: false}
    brake_disc: {rescore: false, filter: true, filter_threshold_mm: 15.0}
    pipe: {rescore: false, filter: true, filter_threshold_mm: 15.0}
    crankshaft: {rescore: true, filter: true, filter_threshold_mm: 10.0}
