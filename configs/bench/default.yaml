# The default benchmark: what `bench run ppf fgr` does without --data.
data: datasets/conrod.h5          # the README quickstart's dataset ...
generate:                         # ... made like this when it is missing
  object: conrod
  scenes: 50
  seed: 0
out: runs/conrod                  # run folder: CSVs, progress, summary (results/ holds the committed study)
estimators: [ppf, fgr]            # run when none are named on the command line
icp: true                         # also report each estimator refined by ICP (<name>+icp)
protocol: deleted                 # single-pose estimators (fgr, ransac): deleted = the thesis' pick-and-remove,
                                  # each pick's points deleted; resettled = one pick per frame of a pick sequence
                                  # (binsim generate --steps N), the pile settled again by physics
workers: null                     # processes per estimator, one CPU each; null = all CPUs
timeout: 900                      # seconds one scene may take before it counts as a timeout
tau_trans: 40.0                   # mm  (thesis operating point)
tau_rot: 30.0                     # degrees
min_visib: 0.1                    # instances less visible than this do not count (BOP: 0.1)
max_sym_disc_step: 0.01           # continuous symmetries sampled this finely, x diameter (BOP: 0.01)
