# Default scene: parts dropped into a box bin, shot from above by an industrial 3D camera.
# World frame: origin at the centre of the bin floor, z up. Lengths in metres, angles in degrees.
seed: 0
count: [1, null]          # parts per scene [min, max]; max null = the part's max_count (thesis maxima);
                          # or "each": every --object part exactly once (the table layout's default)
layout:
  type: bin                 # bin: dropped into the box bin | table: laid apart on a table (configs/scene/table.yaml)
  area: [0.5, 0.4]          # table: the region (x, y) centred on the origin where parts are laid
  min_gap: 0.03             # table: minimum gap between part footprints
  drop_height: 0.005        # table: a part's lowest point above the table when it is let go
bin:
  inner: [0.80, 0.60, 0.30]   # inner length x, width y, height z
  wall: 0.02                  # wall and floor thickness
  mesh: null                  # optional bin mesh (metres, floor at z=0, opening up) instead of the box
  friction: 0.5
  reflectance: 0.5            # diffuse reflectance of the bin, 0..1 (sensor dropouts and ToF noise)
  color: [0.20, 0.35, 0.60]   # albedo of the bin for the rgb image, 0..1 (a blue plastic crate; chosen)
  specular: 0.0               # share of specular reflection, 0..1
table:                      # the table of layout.type table: top at z=0, centred on the origin
  size: [1.6, 1.4]            # x, y; larger than the camera's view, so the white table is all it sees around the parts
  thickness: 0.03
  friction: 0.6
  color: [0.92, 0.92, 0.90]   # albedo, 0..1 (the IAOD report's white table)
  reflectance: 0.8
  specular: 0.0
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
  resettle_time: 2.0          # simulated seconds for the pile to settle again after a change of a sequence
  exact_contact: true         # parts touch within 0.2 mm: Bullet's 1 mm collision margin taken out of the hulls, physics
                              # in 0.1 mm units (docs/physics.md); false: they rest 1 mm above the floor, 2 mm apart, as
                              # datasets made before it was the default (pinned by tests/test_simulate.py's golden cases)
  substeps: 4                 # solver steps per timestep; 1 let dense piles of exact hulls sink up to 3 mm into each
                              # other, 4 keeps them within 0.11 mm (2: 0.35 mm), at about 3x the physics time of margin piles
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
  tilt: null                  # degrees from straight down; set, it places the camera at `distance` from look_at,
                              # tilted towards -y (position is then derived and stored filled in)
  distance: null              # m; null = |position - look_at|
rgb: true                     # also render the colour image (sensor preset's colour camera, binsim.shading)
light:                        # a point light for the colour image
  position: [0.4, -0.5, 2.0]  # world
  ambient: 0.35               # share of the albedo lit everywhere
  diffuse: 0.65               # share lit by the light (Lambert); ambient + diffuse = 1 renders a head-on surface at its albedo
  shadows: true               # cast shadows by a shadow ray to the light
  background: [0.0, 0.0, 0.0] # colour where no surface is hit
sequence:                     # binsim generate --steps/--captures: frames of one scene as it changes
  steps: 0                    # changes after the first frame; each step: one change, settle again, shoot again
  captures: 1                 # noisy captures of every state (fresh sensor noise, same physics)
  changes: {pick: 1.0, assemble: 0.0, none: 0.0}   # weights of the change types (normalised); assemble: table only
  pick: top                   # top: the highest part at least pick_min_visib visible (a robot's pick) | random
  pick_min_visib: 0.5
sensor: gaussian              # preset in configs/sensor/ (binsim sensors), or a preset YAML path
model_points: 4096            # points sampled on each CAD model for the dataset
