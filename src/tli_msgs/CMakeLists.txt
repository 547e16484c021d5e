cmake_minimum_required(VERSION 3.8)
project(tli_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)

set(msg_files
  "msg/Feature.msg"
  "msg/Observation.msg"
  "msg/Episode.msg"
  "msg/LabelFeedback.msg"
  "msg/LearningNeed.msg"
  "msg/EvidenceRequest.msg"
  "msg/VerificationProtocol.msg"
  "msg/LearningPlan.msg"
  "msg/Evidence.msg"
  "msg/ModelInfo.msg"
  "msg/CandidateUpdate.msg"
  "msg/VerificationResult.msg"
  "msg/RoutineStep.msg"
  "msg/ActionRoutine.msg"
  "msg/ExecutedStep.msg"
  "msg/ActionStep.msg"
  "msg/RoutineExecution.msg"
  "msg/DeviceDescription.msg"
  "msg/DisplayReading.msg"
  "msg/Relation.msg"
  "msg/LearningObjects.msg"
  "msg/ThinkingState.msg"
  "msg/OpenSetCheck.msg"
  "msg/Recognition.msg"
)
set(srv_files
  "srv/Recognize.srv"
  "srv/Learn.srv"
  "srv/Recall.srv"
  "srv/PlaceObject.srv"
  "srv/ResetWorld.srv"
  "srv/SelectWorld.srv"
  "srv/EpisodeTruth.srv"
  "srv/ProposeRoutine.srv"
  "srv/DeviceTruth.srv"
)
set(action_files
  "action/Adapt.action"
  "action/ExecuteActions.action"
  "action/PerformTask.action"
)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${msg_files}
  ${srv_files}
  ${action_files}
  DEPENDENCIES builtin_interfaces std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
