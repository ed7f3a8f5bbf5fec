# Default scene: parts dropped into a box bin, shot from above by an industrial 3D camera.
# World frame: origin at the centre of the bin floor, z up. Lengths in metres, angles in degrees.
seed: 0
count: [1, null]          # parts per scene [min, max]; max null = the part's max_count (thesis maxima)
bin:
  inner: [0.80, 0.60, 0.30]   # inner length x, width y, height z
  wall: 0.02                  # wall and floor thickness
  mesh: null                  # optional bin mesh (metres, floor at z=0, opening up) instead of the box
  friction: 0.5
  reflectance: 0.5            # diffuse reflectance of the bin, 0..1 (sensor dropouts and ToF noise)
  specular: 0.0               # share of specular reflection, 0..1
physics:
  timestep: 0.0041666667      # 1/240 s, pybullet's default
  solver_iterations: 10        # 10 keeps interpenetration < 1 mm at half the cost of 20
  rolling_friction: 0.001     # rolling and spinning resistance; without it pipes roll for seconds
  max_time: 6.0               # simulated seconds before giving up on settling
  settle_window: 0.3          # seconds a part must stay below the thresholds to be at rest
  freeze_at_rest: true        # a part at rest becomes static (3x faster piles; later arrivals cannot knock it);
                              # false: full dynamics until all parts rest over the same window
  settle_linear: 0.02         # m/s
  settle_angular: 0.2         # rad/s
  spawn_clearance: 0.002      # minimum gap between spawned parts
  max_spawn_attempts: 200     # per part and height band before the spawn volume grows
camera:
  width: 1280
  height: 1024
  fx: 1650.0                  # pixels; sees the 0.80 x 0.60 bin floor from 1.5 m with margin
  fy: 1650.0
  cx: null                    # principal point, pixels; null = the image centre, (width - 1) / 2
  cy: null                    # null = (height - 1) / 2
  position: [0.0, 0.0, 1.5]   # world
  look_at: [0.0, 0.0, 0.0]
  up: [0.0, 1.0, 0.0]         # world direction that appears as image "up" (-y of the camera)
sensor: gaussian              # preset in configs/sensor/ (binsim sensors), or a preset YAML path
model_points: 4096            # points sampled on each CAD model for the dataset
