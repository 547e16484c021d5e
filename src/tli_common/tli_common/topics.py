"""Default topic, service and action names of the TLI graph (nodes may remap them).

Every name is relative, as ROS drivers' names are: a node started in a namespace
(``-r __ns:=/robot1``, ``tli_graph --namespace /robot1``, a launch file's ``namespace``) resolves
``tli/observations`` to ``/robot1/tli/observations``, so two robots' graphs share a domain
without crossing. Bags and memory's journal hold the resolved names; `resolve` and `relative`
convert between the two. The simulated clock stays the global ``/clock`` (rclpy's time source
subscribes to that absolute name; remap it per namespace).
"""

from __future__ import annotations

COLOR_IMAGE = 'camera/color/image_raw'
DEPTH_IMAGE = 'camera/depth/image_raw'
CAMERA_INFO = 'camera/color/camera_info'
SCALE_WRENCH = 'scale/wrench'

EPISODES = 'tli/world/episode'
LABELS = 'tli/feedback/label'
OBSERVATIONS = 'tli/observations'
PLANS = 'tli/thinking/plan'
EVIDENCE = 'tli/thinking/evidence'
CANDIDATES = 'tli/learning/candidate'
VERIFICATIONS = 'tli/thinking/verification'
LEARNING_OBJECTS = 'tli/learning_objects'
THINKING_STATE = 'tli/thinking/state'
OPEN_SET_CHECKS = 'tli/thinking/open_set'
RECOGNITIONS = 'tli/recognition'
OUTLINES = 'tli/perception/outline'   # the observed object's outline (display only)
DEVICE_DESCRIPTION = 'tli/device/description'
DISPLAY_READINGS = 'tli/perception/display'
ACTION_STEPS = 'tli/robot/steps'
EXECUTIONS = 'tli/thinking/executions'

PLACE_OBJECT = 'tli/world/place_object'
CAPTURE = 'tli/perception/capture'
RESET_WORLD = 'tli/world/reset'
# a device world's RESET_WORLD when it runs beside a tabletop world (remapped out of its way)
DEVICE_RESET = 'tli/device/reset'
SELECT_WORLD = 'tli/world/select'
EPISODE_TRUTH = 'tli/world/episode_truth'
LEARN = 'tli/learning/learn'
RECOGNIZE = 'tli/learning/recognize'
RECALL = 'tli/memory/recall'
ADAPT = 'tli/thinking/adapt'
EXECUTE_ACTIONS = 'tli/robot/execute_actions'
PERFORM_TASK = 'tli/thinking/perform_task'
PROPOSE_ROUTINE = 'tli/learning/propose_routine'
DEVICE_TRUTH = 'tli/world/device_truth'

# Every event the recorder writes to the bag, with its message type.
RECORDED_EVENTS = {
    OBSERVATIONS: 'tli_msgs/msg/Observation',
    EPISODES: 'tli_msgs/msg/Episode',
    LABELS: 'tli_msgs/msg/LabelFeedback',
    PLANS: 'tli_msgs/msg/LearningPlan',
    EVIDENCE: 'tli_msgs/msg/Evidence',
    CANDIDATES: 'tli_msgs/msg/CandidateUpdate',
    VERIFICATIONS: 'tli_msgs/msg/VerificationResult',
    LEARNING_OBJECTS: 'tli_msgs/msg/LearningObjects',
    THINKING_STATE: 'tli_msgs/msg/ThinkingState',
    OPEN_SET_CHECKS: 'tli_msgs/msg/OpenSetCheck',
    RECOGNITIONS: 'tli_msgs/msg/Recognition',
    DEVICE_DESCRIPTION: 'tli_msgs/msg/DeviceDescription',
    DISPLAY_READINGS: 'tli_msgs/msg/DisplayReading',
    ACTION_STEPS: 'tli_msgs/msg/ActionStep',
    EXECUTIONS: 'tli_msgs/msg/RoutineExecution',
}
# The events only a device world (action routines) produces.
DEVICE_EVENTS = {DEVICE_DESCRIPTION, DISPLAY_READINGS, ACTION_STEPS, EXECUTIONS}
RECORDED_SENSORS = {
    COLOR_IMAGE: 'sensor_msgs/msg/Image',
    DEPTH_IMAGE: 'sensor_msgs/msg/Image',
    CAMERA_INFO: 'sensor_msgs/msg/CameraInfo',
    SCALE_WRENCH: 'geometry_msgs/msg/WrenchStamped',
}
# Every topic the memory node ingests into K_t, with its message type: what it subscribes to,
# journals, and takes from a bag when K_t is rebuilt (a subset of RECORDED_EVENTS).
MEMORY_INPUTS = {topic: RECORDED_EVENTS[topic] for topic in (
    OBSERVATIONS, LABELS, PLANS, EVIDENCE, CANDIDATES, VERIFICATIONS, LEARNING_OBJECTS,
    EXECUTIONS, ACTION_STEPS)}


def resolve(name: str, namespace: str = '/') -> str:
    """The fully qualified name of a relative `name` in `namespace` (absolute ones as given)."""
    if not name:
        raise ValueError('an empty name has no resolution')
    if name.startswith('/'):
        return name
    namespace = '/' + namespace.strip('/') if namespace.strip('/') else ''
    return f'{namespace}/{name}'


def relative(fqn: str, namespace: str = '/') -> str | None:
    """The relative name a fully qualified name has in `namespace`; None when it lies outside."""
    prefix = resolve('x', namespace)[:-1]
    if not fqn.startswith(prefix) or len(fqn) == len(prefix):
        return None
    return fqn[len(prefix):]
