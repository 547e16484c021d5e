# An open world that stays open (issue: a second new kind after the first): the known apples,
# bananas and cups of output_adaptation.yaml, unlabelled oranges and clutter after 45 episodes
# (as there), and from the 66th episode on a second unlabelled kind unlike the known ones and
# unlike the oranges in shape, size and colour: green bottles, long cylinders lying on their
# side. Both new kinds must become categories of their own, one after the other.
# Units and every key: see ../SCENARIOS.md.
name: output_adaptation_two_kinds
description: >-
  Experiment 2's kitchen scale with two new kinds arriving at different times: after 45
  episodes unlabelled oranges (balls like the apples, but orange) and clutter appear, after
  65 also unlabelled green bottles (long cylinders lying on their side). Some first frames
  carry a colour cast. Position and weight are uninformative.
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
    probability: 0.08
    colour_gain: [0.55, 1.45]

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
  - name: orange
    category: orange
    shape: sphere
    dimensions: {radius: [0.034, 0.044]}
    mass: [0.1, 0.3]
    colour: {rgb: [0.95, 0.55, 0.05], jitter: 0.03}
    texture: {pattern: noise, contrast: [0.0, 0.3], frequency: [2, 8]}
    placement: {x: [-0.06, 0.06], y: [-0.06, 0.06], yaw: [-180.0, 180.0]}
    labelled: false
    appears_after: 45
    weight: 1.0
  - name: bottle
    category: bottle
    shape: cylinder
    dimensions: {radius: [0.026, 0.032], length: [0.11, 0.13]}
    orientations:
      - {name: on_side, probability: 1.0, rpy: [90.0, 0.0, 0.0]}
    mass: [0.2, 0.4]
    colour: {rgb: [0.15, 0.60, 0.30], jitter: 0.03}
    texture: {pattern: noise, contrast: [0.0, 0.3], frequency: [2, 8]}
    placement: {x: [-0.03, 0.03], y: [-0.03, 0.03], yaw: [-180.0, 180.0]}
    labelled: false
    appears_after: 65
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
  new_categories: [orange, bottle]
  distractors: [clutter]
