# An open world in the format of output_adaptation.yaml, but one where a new category differs
# in shape and size rather than colour: every object is the same jittered beige. The teacher
# labels balls, bricks and cans; after 45 episodes unlabelled pucks (flat discs) appear, which
# the teacher never names, together with 'scrap': boxes of random size and colour (noise, not a
# category). Used by the tests to show that nothing about experiment 2's world is hard-wired.
# Figures: python scripts/open_set_check.py output_adaptation_shapes --seeds 3.
# Units and every key: see ../SCENARIOS.md.
name: output_adaptation_shapes
description: >-
  Wooden toy pieces of one beige colour on a kitchen scale: balls, bricks lying flat and
  standing cans are known; after 45 episodes unlabelled flat pucks and random scrap appear.
  Some first frames carry a colour cast.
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
    rgb: [0.55, 0.42, 0.30]
  scale:
    half_extents: [0.15, 0.15, 0.015]
    position: [0.0, 0.0]
    rgb: [0.35, 0.35, 0.38]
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
  anomalies:
    probability: 0.08
    colour_gain: [0.55, 1.45]

perception:
  offered_features: [shape, size, colour, texture, position, weight]
  initial_features: [shape, size, colour]

objects:
  - name: ball
    category: ball
    shape: sphere
    dimensions: {radius: [0.030, 0.038]}
    mass: [0.05, 0.2]
    colour: {rgb: [0.80, 0.68, 0.50], jitter: 0.03}
    texture: {pattern: noise, contrast: [0.0, 0.2], frequency: [2, 8]}
    placement: {x: [-0.06, 0.06], y: [-0.06, 0.06], yaw: [-180.0, 180.0]}
  - name: brick
    category: brick
    shape: box
    dimensions: {half_extents: [[0.045, 0.055], [0.022, 0.028], [0.018, 0.022]]}
    mass: [0.05, 0.2]
    colour: {rgb: [0.80, 0.68, 0.50], jitter: 0.03}
    texture: {pattern: noise, contrast: [0.0, 0.2], frequency: [2, 8]}
    placement: {x: [-0.06, 0.06], y: [-0.06, 0.06], yaw: [-180.0, 180.0]}
  - name: can
    category: can
    shape: cylinder
    dimensions: {radius: [0.025, 0.030], length: [0.08, 0.10]}
    orientations:
      - {name: upright, probability: 1.0, rpy: [0.0, 0.0, 0.0]}
    mass: [0.05, 0.2]
    colour: {rgb: [0.80, 0.68, 0.50], jitter: 0.03}
    texture: {pattern: noise, contrast: [0.0, 0.2], frequency: [2, 8]}
    placement: {x: [-0.06, 0.06], y: [-0.06, 0.06], yaw: [-180.0, 180.0]}
  - name: puck
    category: puck
    shape: cylinder
    dimensions: {radius: [0.042, 0.048], length: [0.024, 0.030]}
    orientations:
      - {name: flat, probability: 1.0, rpy: [0.0, 0.0, 0.0]}
    mass: [0.05, 0.2]
    colour: {rgb: [0.80, 0.68, 0.50], jitter: 0.03}
    texture: {pattern: noise, contrast: [0.0, 0.2], frequency: [2, 8]}
    placement: {x: [-0.06, 0.06], y: [-0.06, 0.06], yaw: [-180.0, 180.0]}
    labelled: false
    appears_after: 45
    weight: 1.0
  - name: scrap
    category: scrap
    shape: box
    dimensions: {half_extents: [[0.015, 0.06], [0.015, 0.06], [0.01, 0.04]]}
    mass: [0.05, 0.4]
    colour: {rgb: [0.5, 0.5, 0.5], jitter: 0.3}
    texture: {pattern: noise, contrast: [0.0, 0.6], frequency: [1, 16]}
    placement: {x: [-0.06, 0.06], y: [-0.06, 0.06], yaw: [-180.0, 180.0]}
    labelled: false
    appears_after: 45
    weight: 0.35

protocol:
  train_per_round: 45
  test_per_round: 60
  evidence_batch: 40
  rounds: 30

evaluation:
  useful_features: []
  new_categories: [puck]
  distractors: [scrap]
