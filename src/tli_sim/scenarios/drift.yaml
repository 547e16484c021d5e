# A world whose look changes slowly: apples ripen. The teacher labels green apples, small red
# tomatoes and blue cups; from the 60th episode of a session on, every episode moves the
# apples' mean colour a step towards red (drift.colour per episode) until the 100th, where they
# are as red as the tomatoes and only their size (a little larger, the ranges overlap) and
# weight still tell them apart. A model learned before leans on colour; it
# then calls most ripe apples tomatoes, and only new labelled evidence shows it (thinking's
# accuracy watch, `watch_window`). Nothing else changes: no new category, no anomaly.
# Units and every key: see ../SCENARIOS.md.
name: drift
description: >-
  Green apples that ripen to red over the session, beside small red tomatoes and blue cups,
  on a kitchen scale; every object is labelled by the teacher.
seed: 3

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

perception:
  offered_features: [shape, size, colour, texture, position, weight]
  initial_features: [shape, size, colour]

objects:
  - name: apple
    category: apple
    shape: sphere
    dimensions: {radius: [0.031, 0.040]}
    mass: [0.15, 0.3]
    colour: {rgb: [0.35, 0.65, 0.15], jitter: 0.03}
    texture: {pattern: noise, contrast: [0.0, 0.3], frequency: [2, 8]}
    placement: {x: [-0.06, 0.06], y: [-0.06, 0.06], yaw: [-180.0, 180.0]}
    drift: {after: 60, until: 100, colour: [0.012, -0.012, 0.0]}
  - name: tomato
    category: tomato
    shape: sphere
    dimensions: {radius: [0.026, 0.034]}
    mass: [0.05, 0.12]
    colour: {rgb: [0.80, 0.12, 0.12], jitter: 0.03}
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

protocol:
  train_per_round: 30
  test_per_round: 30
  evidence_batch: 20
  rounds: 30

evaluation:
  useful_features: []
