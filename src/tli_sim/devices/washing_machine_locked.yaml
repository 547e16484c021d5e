# A washing machine the robot operates through its camera and real button contacts.
# Loaded by tli_sim.device.load_device_scenario('washing_machine_locked'); simulated by
# tli_sim.device_world.DeviceWorld. Lengths in metres, angles of joints in radians, times in
# simulated seconds.
name: washing_machine_locked
description: >-
  The washing machine of washing_machine.yaml with a child lock: after power-on the program and
  start buttons do nothing until the lock button is pressed (behaviour.lock); power off locks it
  again. Program cycles standard -> heavy -> quick -> rinse -> spin.
seed: 11

# The world around the device: what the simulator sets up, not what the robot knows.
world:
  # A fixed camera above and behind the arm base, looking down at the front panel (OpenGL
  # view, TinyRenderer). With the arm at clear_joints every lamp is visible.
  camera: {width: 160, height: 120, fov: 24.0, eye: [-0.1, 0.0, 1.15], target: [0.65, 0.0, 0.57],
           up: [0.0, 0.0, 1.0], near: 0.05, far: 3.0}
  # The arm (pybullet_data) in front of the panel; a finger is added along its tool axis.
  # home_joints: the pose after reset; clear_joints: a pose that does not occlude the display.
  arm: {urdf: kuka_iiwa/model.urdf, base_position: [0.0, 0.0, 0.0], base_yaw: 0.0,
        home_joints: [0.0, 0.6, 0.0, -1.6, 0.0, 0.9, 0.0],
        clear_joints: [-2.0, 0.8, 0.0, -1.6, 0.0, 0.8, 0.0]}
  # Stepping of the physics.
  physics: {time_step: 0.005, gravity: 9.81}
  # How the arm moves and presses: joint speed limit [rad/s], approach point in front of a
  # button [m], push beyond the button's surface [m], hold of the pushed-in pose [s], joint
  # tolerance that ends a move [rad] and the duration of 'wait' [s].
  motion: {max_joint_speed: 2.0, approach_distance: 0.04, press_depth: 0.012, hold_s: 0.15,
           settle_tolerance: 0.002, wait_s: 0.5}
  # probability: the world's chance that one press attempt lands beside the button;
  # max_attempts: how often the robot's press primitive tries before it reports a failure.
  misses: {probability: 0.03, max_attempts: 3}

# The device itself.
device:
  # A static box; its -x face, facing the arm, is the front panel.
  body: {half_extents: [0.25, 0.3, 0.4], position: [0.9, 0.0, 0.4], rgb: [0.9, 0.9, 0.88]}
  # Buttons on the front panel, each pushed in by the fingertip against a spring; names are
  # arbitrary ids. position: [right, up] from the panel centre as seen from the front [m].
  buttons:
    - {name: power, position: [-0.12, 0.26], radius: 0.015}
    - {name: lock, position: [-0.06, 0.26], radius: 0.012}
    - {name: program, position: [0.0, 0.26], radius: 0.015}
    - {name: start, position: [0.12, 0.26], radius: 0.015}
  # The display: one lamp per legend label, printed on the panel row by row, left to right.
  # centre/pitch/lamp_size place the lamp block ([right, up] of its centre, spacing within
  # and between rows, lamp width and height) [m].
  display:
    rows:
      - [standard, heavy, quick, rinse, spin]
      - [running]
    centre: [0.0, 0.14]
    pitch: [0.05, 0.045]
    lamp_size: [0.032, 0.024]
  # Hidden: only the simulator and the evaluator read this.
  behaviour:
    power: power                # the button that toggles power
    select: program             # advances the selected mode
    confirm: start              # starts the selected mode
    lock: lock                  # releases the child lock (select and confirm work then)
    modes: [standard, heavy, quick, rinse, spin]   # order the select button cycles through
    default_mode: standard      # selected after power-on
    running_lamp: running       # lamp lit while running
    boot_time_s: 0.2            # presses within this time after power-on are ignored
    display_latency_s: 0.3      # lamps show the state this long after it changed
    confirm_hold_s: 0.0         # > 0: confirm must be held at least this long

# What the robot is given (passed to thinking as parameters), not the behaviour.
robot:
  # Run the quick program: done when the quick and running lamps are lit, within the limit.
  # The reactive routine (a press more than washing_machine's) is too slow for the limit;
  # pressing alone (power, lock, program x2, start) is in time.
  task: {target: quick, done_labels: [quick, running], time_limit_s: 8.0}
  # A_0, the reactive routine: power, release the lock, then press program, look, judge,
  # until quick is lit.
  initial_routine:
    - press:power
    - press:lock
    - {loop: [press:program, wait, observe, judge], max: 8}
    - press:start
    - wait
    - observe
    - judge

# How the experiment is scored.
evaluation:
  test_tasks: 5
