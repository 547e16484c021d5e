# Experiment 1, texture variant: tile, placemat, sponge and soap on a scale. Every object has
# the same colour distribution; the surface pattern (texture) is what tells them apart. Shape
# and size (X_0) separate the flat pair from the thick pair but not the objects within a pair
# (scripts/scenario_check.py: about 0.46 with 40 training episodes, 0.92 with texture added).
# Units and every key: see ../SCENARIOS.md.
name: feature_adaptation_texture
description: >-
  Four boxes of one beige colour seen from above on a scale. Tile and placemat are the same
  flat square, sponge and soap the same thick bar; the tile is checkered, the placemat striped,
  the sponge speckled and the soap plain. Texture tells them apart; colour, position and weight
  do not.
seed: 2

world:
  camera:
    width: 160
    height: 120
    fov: 38.0
    eye: [0.0, 0.0, 1.23]
    target: [0.0, 0.0, 0.73]
    up: [0.0, 1.0, 0.0]
    near: 0.1
    far: 2.0
  table:
    half_extents: [0.5, 0.4, 0.35]
    position: [0.0, 0.0]
    rgb: [0.40, 0.45, 0.50]
  scale:
    half_extents: [0.15, 0.15, 0.015]
    position: [0.0, 0.0]
    rgb: [0.25, 0.27, 0.25]
  arm:
    urdf: kuka_iiwa/model.urdf
    base_position: [0.0, -0.65, 0.0]
    base_yaw: 90.0
    home_joints: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  physics:
    time_step: 0.005
    settle_steps: 200
    observe_steps: 20
    drop_height: 0.005
    gravity: 9.81
    lateral_friction: 1.0
    rolling_friction: 0.002
    spinning_friction: 0.002
  noise:
    depth_std: 0.003
    colour_std: 4.0
    force_std: 0.05

perception:
  offered_features: [shape, size, colour, texture, position, weight]
  initial_features: [shape, size]

objects:
  - name: tile
    category: tile
    shape: box
    dimensions: {half_extents: [[0.04, 0.05], [0.04, 0.05], [0.005, 0.008]]}
    mass: [0.05, 0.3]
    colour: {rgb: [0.55, 0.50, 0.38], jitter: 0.06}
    texture: {pattern: checker, contrast: [0.6, 0.8], frequency: [2, 3]}
    placement: {x: [-0.07, 0.07], y: [-0.07, 0.07], yaw: [-180.0, 180.0]}
  - name: placemat
    category: placemat
    shape: box
    dimensions: {half_extents: [[0.04, 0.05], [0.04, 0.05], [0.005, 0.008]]}
    mass: [0.05, 0.3]
    colour: {rgb: [0.55, 0.50, 0.38], jitter: 0.06}
    texture: {pattern: stripes, contrast: [0.4, 0.6], frequency: [3, 5]}
    placement: {x: [-0.07, 0.07], y: [-0.07, 0.07], yaw: [-180.0, 180.0]}
  - name: sponge
    category: sponge
    shape: box
    dimensions: {half_extents: [[0.045, 0.055], [0.028, 0.036], [0.015, 0.022]]}
    mass: [0.05, 0.3]
    colour: {rgb: [0.55, 0.50, 0.38], jitter: 0.06}
    texture: {pattern: noise, contrast: [0.5, 0.7], frequency: [8, 10]}
    placement: {x: [-0.07, 0.07], y: [-0.07, 0.07], yaw: [-180.0, 180.0]}
  - name: soap
    category: soap
    shape: box
    dimensions: {half_extents: [[0.045, 0.055], [0.028, 0.036], [0.015, 0.022]]}
    mass: [0.05, 0.3]
    colour: {rgb: [0.55, 0.50, 0.38], jitter: 0.06}
    texture: {pattern: none, contrast: [0.0, 0.0], frequency: [1, 1]}
    placement: {x: [-0.07, 0.07], y: [-0.07, 0.07], yaw: [-180.0, 180.0]}

protocol:
  train_per_round: 40
  test_per_round: 60
  evidence_batch: 40
  rounds: 30

evaluation:
  useful_features: [texture]
