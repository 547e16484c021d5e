"""Default topic, service and action names of the TLI graph (nodes may remap them)."""

COLOR_IMAGE = '/camera/color/image_raw'
DEPTH_IMAGE = '/camera/depth/image_raw'
CAMERA_INFO = '/camera/color/camera_info'
SCALE_WRENCH = '/scale/wrench'

EPISODES = '/tli/world/episode'
LABELS = '/tli/feedback/label'
OBSERVATIONS = '/tli/observations'
PLANS = '/tli/thinking/plan'
EVIDENCE = '/tli/thinking/evidence'
CANDIDATES = '/tli/learning/candidate'
VERIFICATIONS = '/tli/thinking/verification'
LEARNING_OBJECTS = '/tli/learning_objects'
THINKING_STATE = '/tli/thinking/state'
OPEN_SET_CHECKS = '/tli/thinking/open_set'

PLACE_OBJECT = '/tli/world/place_object'
RESET_WORLD = '/tli/world/reset'
EPISODE_TRUTH = '/tli/world/episode_truth'
LEARN = '/tli/learning/learn'
RECOGNIZE = '/tli/learning/recognize'
RECALL = '/tli/memory/recall'
ADAPT = '/tli/thinking/adapt'
EXECUTE_ACTIONS = '/tli/robot/execute_actions'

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
}
RECORDED_SENSORS = {
    COLOR_IMAGE: 'sensor_msgs/msg/Image',
    DEPTH_IMAGE: 'sensor_msgs/msg/Image',
    CAMERA_INFO: 'sensor_msgs/msg/CameraInfo',
    SCALE_WRENCH: 'geometry_msgs/msg/WrenchStamped',
}
