# An open world whose new kind looks like a known one under the odd views (issue: the new kind
# under the same odd views as the known kinds): the known apples, bananas and cups of
# output_adaptation.yaml, every transient anomaly of output_adaptation_anomalies.yaml (a colour
# cast, an occluding plate, a partial view, motion blur) on 18 % of the episodes' first frames,
# and after 45 episodes unlabelled red dominoes: the apples' colour, a box about as long as an
# apple is wide and half as wide. An occluded or partial domino is a red patch like an apple.
# Units and every key: see ../SCENARIOS.md.
name: output_adaptation_lookalike
description: >-
  Experiment 2's kitchen scale with the shipped anomalies and a new kind that shares a known
  kind's colour: after 45 episodes unlabelled red dominoes (boxes as red as the apples) and
  clutter appear. Some first frames carry a colour cast, a plate in front of the
  object, a camera turned off to one side or motion blur. Position and weight are
  uninformative.
seed: 1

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
    probability: 0.18
    colour_gain: [0.55, 1.45]
    occlusion: [0.2, 0.6]
    partial_view: [0.2, 0.6]
    motion_blur: [0.02, 0.06]

perception:
  offered_features: [shape, size, colour, texture, position, weight]
  initial_features: [shape, size, colour]

objects:
  - name: apple
    category: apple
    shape: sphere
    dimensions: {radius: [0.034, 0.044]}
    mass: [0.1, 0.3]
    colour: {rgb: [0.80, 0.10, 0.20], jitter: 0.03}
    texture: {pattern: noise, contrast: [0.0, 0.3], frequency: [2, 8]}
    placement: {x: [-0.06, 0.06], y: [-0.06, 0.06], yaw: [-180.0, 180.0]}
  - name: banana
    category: banana
    shape: capsule
    dimensions: {radius: [0.018, 0.024], length: [0.06, 0.09]}
    orientations:
      - {name: on_side, probability: 1.0, rpy: [90.0, 0.0, 0.0]}
    mass: [0.1, 0.3]
    colour: {rgb: [0.90, 0.80, 0.10], jitter: 0.03}
    texture: {pattern: noise, contrast: [0.0, 0.3], frequency: [2, 8]}
    placement: {x: [-0.06, 0.06], y: [-0.06, 0.06], yaw: [-180.0, 180.0]}
  - name: cup
    category: cup
    shape: cylinder
    dimensions: {radius: [0.035, 0.042], length: [0.07, 0.09]}
    orientations:
      - {name: upright, probability: 1.0, rpy: [0.0, 0.0, 0.0]}
    mass: [0.1, 0.3]
    colour: {rgb: [0.20, 0.35, 0.80], jitter: 0.03}
    texture: {pattern: noise, contrast: [0.0, 0.3], frequency: [2, 8]}
    placement: {x: [-0.06, 0.06], y: [-0.06, 0.06], yaw: [-180.0, 180.0]}
  - name: domino
    category: domino
    shape: box
    dimensions: {half_extents: [[0.036, 0.044], [0.020, 0.025], [0.020, 0.025]]}
    mass: [0.2, 0.4]
    colour: {rgb: [0.80, 0.10, 0.20], jitter: 0.03}
    texture: {pattern: noise, contrast: [0.0, 0.3], frequency: [2, 8]}
    placement: {x: [-0.06, 0.06], y: [-0.06, 0.06], yaw: [-180.0, 180.0]}
    labelled: false
    appears_after: 45
    weight: 1.0
  - name: clutter
    category: clutter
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
  new_categories: [domino]
  distractors: [clutter]
