# Experiment 1 (adaptive input feature discovery): banana, apple, cup, bottle on a scale.
# Shape and size (X_0) are only partly informative (scripts/scenario_check.py: about 0.45
# accuracy with 40 training episodes); colour is the useful feature; texture, position and weight
# have the same distribution for every category.
# Units and every key: see ../SCENARIOS.md.
name: feature_adaptation
description: >-
  Four toy objects moulded in two shapes, seen from above on a kitchen scale: apples and cups
  are balls, bananas and bottles are capsules lying on their side whose length overlaps the
  balls' diameter, all with the same size range. Shape and size (X_0) cannot tell the four
  apart; colour can; texture, position and weight have the same distribution for every object.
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

perception:
  offered_features: [shape, size, colour, texture, position, weight]
  initial_features: [shape, size]

objects:
  - name: banana
    category: banana
    shape: capsule
    dimensions: {radius: [0.033, 0.045], length: [0.002, 0.022]}
    orientations:
      - {name: on_side, probability: 1.0, rpy: [90.0, 0.0, 0.0]}
    mass: [0.1, 0.4]
    colour: {rgb: [0.80, 0.70, 0.05], jitter: 0.08}
    texture: {pattern: noise, contrast: [0.0, 0.3], frequency: [2, 8]}
    placement: {x: [-0.07, 0.07], y: [-0.07, 0.07], yaw: [-180.0, 180.0]}
  - name: apple
    category: apple
    shape: sphere
    dimensions: {radius: [0.033, 0.045]}
    mass: [0.1, 0.4]
    colour: {rgb: [0.90, 0.35, 0.25], jitter: 0.08}
    texture: {pattern: noise, contrast: [0.0, 0.3], frequency: [2, 8]}
    placement: {x: [-0.07, 0.07], y: [-0.07, 0.07], yaw: [-180.0, 180.0]}
  - name: cup
    category: cup
    shape: sphere
    dimensions: {radius: [0.033, 0.045]}
    mass: [0.1, 0.4]
    colour: {rgb: [0.35, 0.50, 0.75], jitter: 0.08}
    texture: {pattern: noise, contrast: [0.0, 0.3], frequency: [2, 8]}
    placement: {x: [-0.07, 0.07], y: [-0.07, 0.07], yaw: [-180.0, 180.0]}
  - name: bottle
    category: bottle
    shape: capsule
    dimensions: {radius: [0.033, 0.045], length: [0.002, 0.022]}
    orientations:
      - {name: on_side, probability: 1.0, rpy: [90.0, 0.0, 0.0]}
    mass: [0.1, 0.4]
    colour: {rgb: [0.30, 0.80, 0.40], jitter: 0.08}
    texture: {pattern: noise, contrast: [0.0, 0.3], frequency: [2, 8]}
    placement: {x: [-0.07, 0.07], y: [-0.07, 0.07], yaw: [-180.0, 180.0]}

protocol:
  train_per_round: 40
  test_per_round: 60
  evidence_batch: 40
  rounds: 30

evaluation:
  useful_features: [colour]
