"""The composed graph on device worlds: thinking reconstructs the routine from its own execution
history, verifies it by repeated execution and only then replaces A_t; memory keeps every
execution; a machine with another mode order gives another routine (nothing is hard-wired)."""

import pytest

from tli_bringup.device_driver import task_succeeded
from tli_bringup.graph import composed_graph
from tli_bringup.graph_config import GraphConfig
from tli_msgs.msg import Relation, RoutineStep
from tli_sim.device import load_device_scenario


def run_tasks(driver, device, count, seed):
    task = device.robot.task
    records = []
    for number in range(count):
        driver.reset(seed * 1000 + number)
        result = driver.perform(task.target, task.done_labels, task.time_limit_s)
        truth = driver.device_truth()
        records.append((result, truth, task_succeeded(truth, task.target, task.time_limit_s)))
    return records


def adopted(objects):
    names = {r.name: r for r in objects.routines}
    return [names[r.routine] for r in objects.relations
            if r.kind == Relation.KIND_ACTION and r.routine in names]


@pytest.mark.parametrize('device_name', ['washing_machine', 'washing_machine_reordered',
                                         'washing_machine_confirm', 'washing_machine_hold',
                                         'washing_machine_locked'])
def test_proposed_reconstructs_verifies_and_adopts(device_name):
    device = load_device_scenario(device_name)
    config = GraphConfig(scenario=device_name, seed=3, strategy='proposed')
    with composed_graph(config, quiet=True) as driver:
        driver.wait_for_graph()
        records = run_tasks(driver, device, 6, seed=3)
        purposes = [e.purpose for e in driver.executions]
        # two reactive executions as history, then the candidate runs as verification
        assert purposes[:4] == ['task', 'task', 'verification', 'verification'], purposes
        reactive = driver.executions[0]
        assert reactive.goal_reached
        # On the default machine (and the ones that want their start confirmed or held) A_0 is
        # too slow for the task; on the reordered one it is in time, yet two thirds of its
        # steps only look and decide: inefficient as well.
        assert records[0][2] == reactive.in_time == (device_name == 'washing_machine_reordered')
        # the candidate was published before it was verified, and accepted after the runs
        assert driver.candidates and driver.candidates[0].routine.steps
        # every selection's outcome is on record: the first one, on a single execution, found
        # too little to learn from (inconclusive); the candidate was accepted after its runs
        candidates = {c.candidate_id for c in driver.candidates}
        judged = [v for v in driver.verifications if v.candidate_id in candidates]
        assert [v.accepted for v in judged] == [True]
        assert all(v.inconclusive and not v.accepted for v in driver.verifications
                   if v.candidate_id not in candidates)
        routines = adopted(driver.objects[-1])
        assert len(routines) == 1 and not routines[0].reactive
        acting = [s.action for s in routines[0].steps]
        initial = [s.action for s in device.robot.initial_routine.steps]
        assert set(acting) <= set(initial) and 'observe' not in acting
        # every press of the reactive executions that reached the goal, none of its looking
        assert acting == [s.action for s in reactive.steps if s.kind == 0]
        assert len(acting) < len(reactive.steps)
        # the new routine serves the later tasks, in time, by the device's ground truth
        for result, truth, success in records[2:]:
            assert success, (result.message, truth.running_mode, truth.start_time)
        # the robot's own timing (until its finger felt the last press) is the device's
        for result, truth, _ in records:
            assert abs(result.duration - truth.start_time) < 0.05, (result.duration, truth)
        assert all(r.routine_length == len(acting) for r, _, _ in records[4:])
        # memory holds the whole history
        assert [e.execution_id for e in driver.recall_executions()] == [
            e.execution_id for e in driver.executions]
        assert len(driver.steps) >= sum(len(e.steps) for e in driver.executions) - sum(
            s.kind == 2 for e in driver.executions for s in e.steps)
    expected = {'washing_machine': 4, 'washing_machine_reordered': 3,
                'washing_machine_confirm': 5, 'washing_machine_hold': 4,
                'washing_machine_locked': 5}[device_name]
    assert len(acting) == expected
    if device_name == 'washing_machine_confirm':
        # a machine that wants its start pressed twice gets a routine that presses it twice
        assert acting[-2:] == ['press:start', 'press:start']
    if device_name == 'washing_machine_hold':
        # one whose start must be held gets a routine that holds it
        assert acting[-1] == 'hold:start' and 'press:start' not in acting
    if device_name == 'washing_machine_locked':
        # one with a child lock gets a routine that releases it before it selects
        assert acting[:2] == ['press:power', 'press:lock']


def test_fixed_keeps_the_reactive_routine():
    device = load_device_scenario('washing_machine')
    with composed_graph(GraphConfig(scenario='washing_machine', seed=4, strategy='fixed'),
                        quiet=True) as driver:
        driver.wait_for_graph()
        records = run_tasks(driver, device, 3, seed=4)
        # a task whose goal was not reached in time ends ABORTED, with the reason
        from action_msgs.msg import GoalStatus
        assert driver.last_status == GoalStatus.STATUS_ABORTED
        assert 'too late' in records[-1][0].message and not records[-1][0].success
        assert adopted(driver.objects[-1]) == []
        assert [r.routine_length for r, _, _ in records] == [13, 13, 13]
        # it reaches the target mode, too late for the task
        assert all(t.running_mode == device.robot.task.target for _, t, _ in records)
        assert not any(s for _, _, s in records)
    # quiet is undone on exit: logger levels are process-wide by name
    from rclpy.logging import LoggingSeverity, get_logger
    assert get_logger('thinking_node').get_effective_level() == LoggingSeverity.INFO


def test_device_graph_records_every_event_and_survives_bad_input(tmp_path):
    import math

    from rclpy.action import ActionClient
    from rosbags.rosbag2 import Reader
    from tli_bringup.driver import DriverError
    from tli_common import topics
    from tli_common.bag_format import build_typestore
    from tli_msgs.action import PerformTask
    from tli_msgs.msg import RoutineExecution
    from tli_msgs.srv import ProposeRoutine

    device = load_device_scenario('washing_machine')
    bag = tmp_path / 'bag'
    with composed_graph(GraphConfig(scenario='washing_machine', seed=5, bag=str(bag)),
                        quiet=True) as driver:
        driver.wait_for_graph()
        # malformed goals are refused, the server keeps serving
        client = ActionClient(driver, PerformTask, topics.PERFORM_TASK)
        for goal in (PerformTask.Goal(target=''),
                     PerformTask.Goal(target='quick', time_limit=math.nan)):
            sent = client.send_goal_async(goal)
            driver.spin_until(sent.done, 10.0, 'goal response')
            assert not sent.result().accepted
        # a malformed execution and a bad ProposeRoutine request are refused, nothing stored
        bad = driver.create_publisher(RoutineExecution, topics.EXECUTIONS, 10)
        bad.publish(RoutineExecution(execution_id='', routine='x'))
        propose = driver.create_client(ProposeRoutine, topics.PROPOSE_ROUTINE)
        with pytest.raises(DriverError, match='refused'):
            driver.call(propose, ProposeRoutine.Request())
        # a reactive task cancelled after its first step ends cancelled; the partial
        # execution is kept (it reached no goal)
        from action_msgs.msg import GoalStatus
        driver.reset(99)
        feedback = []
        sent = client.send_goal_async(
            PerformTask.Goal(target=device.robot.task.target,
                             done_labels=list(device.robot.task.done_labels)),
            feedback_callback=lambda msg: feedback.append(msg.feedback))
        driver.spin_until(sent.done, 10.0, 'goal response')
        handle = sent.result()
        assert handle.accepted
        driver.spin_until(lambda: feedback, 30.0, 'the first step')
        handle.cancel_goal_async()
        result = handle.get_result_async()
        driver.spin_until(result.done, 60.0, 'the cancelled task')
        assert result.result().status == GoalStatus.STATUS_CANCELED
        driver.spin_until(lambda: any(e.execution_id for e in driver.executions), 10.0,
                          'the cancelled execution')
        cancelled = next(e for e in driver.executions if e.execution_id)
        assert not cancelled.goal_reached and 0 < len(cancelled.steps) < 13
        records = run_tasks(driver, device, 4, seed=5)
        assert all(s for _, _, s in records[2:])
        from action_msgs.msg import GoalStatus
        assert driver.last_status == GoalStatus.STATUS_SUCCEEDED
        # memory kept the robot's executions, not the malformed one (the bag has all)
        assert [e.execution_id for e in driver.recall_executions()] == [
            e.execution_id for e in driver.executions if e.execution_id]
    store = build_typestore()
    with Reader(bag) as reader:
        counts = {topics.relative(c.topic): c.msgcount
                  for c in reader.connections}
        for topic in topics.DEVICE_EVENTS | {topics.PLANS, topics.EVIDENCE, topics.CANDIDATES,
                                             topics.VERIFICATIONS, topics.LEARNING_OBJECTS}:
            assert counts.get(topic, 0) > 0, f'no {topic} in the bag: {counts}'
        executions = [store.deserialize_cdr(raw, c.msgtype) for c, _, raw in reader.messages()
                      if c.topic == topics.resolve(topics.EXECUTIONS)]
    executions = [e for e in executions if e.execution_id]
    assert [e.purpose for e in executions] == ['task', 'task', 'task', 'verification',
                                               'verification']
    assert counts[topics.ACTION_STEPS] >= sum(
        sum(s.kind != 2 for s in e.steps) for e in executions)


def test_a_routine_whose_observations_matter_is_not_compressed():
    """A shared machine powers on with the last user's program: the loop count varies, so
    learning finds no open-loop routine and thinking keeps looking at the display."""
    device = load_device_scenario('washing_machine_shared')
    config = GraphConfig(scenario='washing_machine_shared', seed=3, strategy='proposed')
    with composed_graph(config, quiet=True) as driver:
        driver.wait_for_graph()
        records = run_tasks(driver, device, 4, seed=3)
        assert {len(e.steps) for e in driver.executions} == {9, 13}   # one or two loops
        assert driver.plans, 'the inefficiency was a need'
        assert driver.candidates == []
        assert driver.verifications and not any(v.accepted for v in driver.verifications)
        assert adopted(driver.objects[-1]) == []
        assert all(success for _, _, success in records)   # the reactive routine does the job
        assert any(c.endswith('-none') for c in driver.state.rejected_candidates)


def test_a_worn_machine_that_drops_presses_gets_no_unverified_routine():
    """The worn machine drops one press in ten although the button went in: the robot feels
    every press, yet some tasks fail. Nothing tells thinking so: a candidate is adopted only
    after all its verification runs succeeded, a failed run rejects it at once, and an adopted
    routine that then fails a task is dropped (the next task runs the reactive routine) unless
    its record beats the reactive routine's (R_t^act then carries its success rate, below 1;
    the rule itself: tests/thinking/test_actions_branch.py)."""
    device = load_device_scenario('washing_machine_worn')
    config = GraphConfig(scenario='washing_machine_worn', seed=3, strategy='proposed')
    with composed_graph(config, quiet=True) as driver:
        driver.wait_for_graph()
        records = run_tasks(driver, device, 10, seed=3)
        executions = [e for e in driver.executions if e.execution_id]
        candidates = {c.candidate_id for c in driver.candidates}
        verdicts = [v for v in driver.verifications if v.candidate_id in candidates]
        kept = {r.routine for o in driver.objects for r in o.relations
                if r.kind == Relation.KIND_ACTION and r.reliability < 1.0}
    assert len(executions) == 10
    assert sum(truth.dropped_presses for _, truth, _ in records) > 0
    # the robot felt every press of the tasks that failed with a dropped press
    dropped = [e for (_, truth, success), e in zip(records, executions)
               if truth.dropped_presses and not success]
    assert dropped and all(s.success for e in dropped for s in e.steps
                           if s.kind == RoutineStep.KIND_ACT)
    initial = device.robot.initial_routine.name
    # verification runs come in blocks: each ends at its first failure or after the runs asked
    blocks, block = [], []
    for e in executions:
        if e.purpose == 'verification':
            block.append(e.success)
            if not e.success or len(block) == 2:
                blocks.append(block)
                block = []
        elif block:
            raise AssertionError(f'a task ran in the middle of a verification: {block}')
    assert [v.accepted for v in verdicts] == [all(b) for b in blocks], (verdicts, blocks)
    # an adopted routine that failed a task was dropped (the next task is the reactive one) or
    # kept on its record
    for e, after in zip(executions, executions[1:]):
        if e.purpose == 'task' and e.routine != initial and not e.success:
            assert (after.routine == initial or after.purpose == 'verification'
                    or after.routine in kept), (e, after)


def test_a_closed_graph_leaves_no_action_server_behind():
    """rclpy's destroy_node leaves action servers to the garbage collector: the earlier graphs'
    PerformTask servers stayed on the domain while anything still referred to them (a test's
    driver, a traceback), and a later graph's client waited on four of them."""
    config = GraphConfig(scenario='washing_machine', seed=3, strategy='proposed')
    with composed_graph(config, quiet=True) as first:
        first.wait_for_graph()
    with composed_graph(config, quiet=True) as driver:
        driver.wait_for_graph()
        name = driver.resolve_service_name(driver._perform._action_name)
        send_goal = f'{name}/_action/send_goal'
        driver.spin_until(lambda: driver.count_services(send_goal) <= 1, 10.0,
                          "the first graph's PerformTask server to leave the graph")
        assert driver.count_services(send_goal) == 1
    assert first.peers   # the first graph's nodes are still referred to here
