"""In-process node tests: one node at a time in this process, driven through its topics."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import rclpy
from conftest import CONFIG
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, String

from hop_vmc.config import load_robot_model
from hop_vmc.conversions import (
    STAMP_LABEL,
    current_cmd_from_msg,
    current_cmd_to_msg,
    joint_state_to_msg,
    labelled_to_msg,
    stamp_ns,
    time_from_ns,
)
from hop_vmc.kinematics import inverse_kinematics
from hop_vmc.ros_common import CONTROL_QOS, LATCHED_QOS, SETPOINT_QOS
from hop_vmc.vmc import VMC_TARGET_FIELDS, vmc_step

from graph import until


@pytest.fixture
def ros():
    ctx = Context()
    rclpy.init(context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    nodes = []

    def add(node):
        nodes.append(node)
        executor.add_node(node)
        return node

    def spin_until(cond, timeout_s=10.0):
        return until(cond, timeout_s, lambda: executor.spin_once(timeout_sec=0.02))

    yield ctx, add, spin_until
    executor.shutdown()
    for node in nodes:
        node.destroy_node()
    rclpy.shutdown(context=ctx)


def _client(ctx, name="tester"):
    return rclpy.create_node(name, context=ctx)


def test_vmc_node_answers_each_joint_state_with_stamped_currents(ros):
    from hop_vmc.node import VmcNode

    ctx, add, spin_until = ros
    vmc = add(VmcNode(context=ctx))
    client = add(_client(ctx))
    got: list[Float64MultiArray] = []
    client.create_subscription(Float64MultiArray, "/hop/current_cmd", got.append, CONTROL_QOS)
    js = client.create_publisher(JointState, "/joint_states", CONTROL_QOS)
    model = load_robot_model(CONFIG / "robot.yaml")
    q = inverse_kinematics(model.geometry, 0.45, 0.05)
    qd = np.array([0.3, -0.2])
    stamp = time_from_ns(1_234_000_000)
    assert spin_until(lambda: js.get_subscription_count() > 0 and vmc.count_publishers("/joint_states") > 0)
    assert spin_until(lambda: (js.publish(joint_state_to_msg(stamp, ["joint2", "joint1"], q[::-1], qd[::-1], [0, 0]))
                               or bool(got)))
    current, answered = current_cmd_from_msg(got[-1], 2)
    assert answered == 1_234_000_000
    assert got[-1].layout.dim[1].label == STAMP_LABEL
    flight = np.array([0.5, 0.0, 1000.0, 30.0, 100.0, 4.0])  # robot.yaml's flight VMC until a target comes
    np.testing.assert_allclose(current, vmc_step(model.geometry, model.actuator, q, qd, flight).current_a)


def test_vmc_node_answers_a_late_joint_state_for_the_leg_as_it_will_be(ros):
    """A joint state answered more than a period after its stamp (on the node's clock, here the
    ROS time set by /clock, so that the test's own timing plays no part) has its command computed
    for q + q_dot * lead, lead the periods beyond the first; in time, on another clock or with
    vmc.latency_compensation false, for q as sampled."""
    from rosgraph_msgs.msg import Clock

    from hop_vmc.node import VmcNode

    ctx, add, spin_until = ros
    vmc = add(VmcNode(context=ctx, parameter_overrides=[Parameter("use_sim_time", value=True)]))
    client = add(_client(ctx))
    clock = client.create_publisher(Clock, "/clock", CONTROL_QOS)
    now_ns = 1_000_000_000_000
    assert spin_until(lambda: (clock.publish(Clock(clock=time_from_ns(now_ns)))
                               or vmc.get_clock().now().nanoseconds == now_ns))
    model = load_robot_model(CONFIG / "robot.yaml")
    q = inverse_kinematics(model.geometry, 0.45, 0.05)
    qd = np.array([-4.0, 4.0])   # the leg extending fast, as in a takeoff
    flight = np.array([0.5, 0.0, 1000.0, 30.0, 100.0, 4.0])

    def answered(age_ns: int) -> np.ndarray:
        msg = joint_state_to_msg(time_from_ns(now_ns - age_ns), ["joint1", "joint2"], q, qd, [0, 0])
        return np.array(current_cmd_from_msg(vmc.answer(msg)[0], 2)[0])

    def at(lead_s: float) -> np.ndarray:
        return vmc_step(model.geometry, model.actuator, q + lead_s * qd, qd, flight).current_a

    np.testing.assert_allclose(answered(1_000_000), at(0.0))          # 1 ms: in time for the next SYNC
    np.testing.assert_allclose(answered(5_000_000), at(0.004))        # 5 ms: acts 2 periods late
    np.testing.assert_allclose(answered(60_000_000), at(0.006))       # capped at vmc.max_command_lead_s
    np.testing.assert_allclose(answered(now_ns - 5_000_000), at(0.0))  # a simulator's stamps from 0
    assert vmc.counts["late_answers"] == 2
    assert np.abs(at(0.004) - at(0.0)).max() > 0.5   # the look-ahead matters at this speed
    assert vmc.set_parameters([Parameter("vmc.latency_compensation", value=False)])[0].successful
    np.testing.assert_allclose(answered(5_000_000), at(0.0))


def test_vmc_node_rejects_bad_targets_and_input_and_zeroes_on_shutdown(ros):
    from hop_vmc.node import VmcNode

    ctx, add, spin_until = ros
    vmc = add(VmcNode(context=ctx))
    client = add(_client(ctx))
    got: list[Float64MultiArray] = []
    client.create_subscription(Float64MultiArray, "/hop/current_cmd", got.append, CONTROL_QOS)
    target = client.create_publisher(Float64MultiArray, "/hop/vmc_target", LATCHED_QOS)
    js = client.create_publisher(JointState, "/joint_states", CONTROL_QOS)
    assert spin_until(lambda: target.get_subscription_count() > 0 and js.get_subscription_count() > 0)
    before = vmc.target
    for values in ([0.69, 0.0, 1000, 30, 100, 4], [0.5, 0.0, 1e7, 30, 100, 4], [0.5, 0.0]):
        msg = labelled_to_msg(VMC_TARGET_FIELDS[:len(values)], values)
        target.publish(msg)
        count = vmc.counts["rejected_targets"]
        assert spin_until(lambda: vmc.counts["rejected_targets"] > count)
    assert vmc.target == before
    good = [0.55, 0.0, 1500.0, 0.0, 100.0, 4.0]
    target.publish(labelled_to_msg(VMC_TARGET_FIELDS, good))
    assert spin_until(lambda: list(vmc.target.as_tuple()) == good)
    # a joint state with NaN gives zero current
    js.publish(joint_state_to_msg(time_from_ns(5), ["joint1", "joint2"], [math.nan, 0.0], [0.0, 0.0], [0, 0]))
    assert spin_until(lambda: vmc.counts["bad_joint_states"] == 1 and bool(got))
    assert list(got[-1].data) == [0.0, 0.0]
    # a live change out of range is refused
    result = vmc.set_parameters([Parameter("vmc.angle_stiffness_nm_per_rad", value=-5.0)])[0]
    assert not result.successful
    got.clear()
    vmc.on_exit()
    assert spin_until(lambda: bool(got)) and all(list(m.data) == [0.0, 0.0] for m in got)


def test_planner_node_validates_targets_and_sets_the_flight_vmc(ros):
    from hop_height.node import PlannerNode

    ctx, add, spin_until = ros
    planner = add(PlannerNode(context=ctx, parameter_overrides=[Parameter("planner.initial_target_m", value=0.5)]))
    client = add(_client(ctx))
    targets: list[Float64MultiArray] = []
    phases: list[str] = []
    client.create_subscription(Float64MultiArray, "/hop/vmc_target", targets.append, LATCHED_QOS)
    client.create_subscription(String, "/hop/phase", lambda m: phases.append(m.data), LATCHED_QOS)
    pub = client.create_publisher(Float64, "/hop/target_height", SETPOINT_QOS)
    js = client.create_publisher(JointState, "/joint_states", CONTROL_QOS)
    assert spin_until(lambda: pub.get_subscription_count() > 0 and js.get_subscription_count() > 0)
    for bad in (math.nan, -1.0, 5.0):
        pub.publish(Float64(data=bad))
    assert spin_until(lambda: planner.counts["rejected_targets"] == 3)
    assert planner.state.target_m == 0.5
    pub.publish(Float64(data=0.42))
    assert spin_until(lambda: planner.state.target_m == 0.42)
    model = load_robot_model(CONFIG / "robot.yaml")
    q = inverse_kinematics(model.geometry, 0.5, 0.0)
    js.publish(joint_state_to_msg(time_from_ns(0), ["joint1", "joint2"], q, [0.0, 0.0], [0, 0]))
    assert spin_until(lambda: bool(targets))
    assert list(targets[-1].data) == [0.5, 0.0, 1000.0, 30.0, 100.0, 4.0]
    assert [d.label for d in targets[-1].layout.dim] == list(VMC_TARGET_FIELDS)


def test_planner_node_takes_speed_targets_only_on_the_boom_and_in_range(ros):
    """/hop/target_speed: refused with a log on the rail (forward.enabled false) and, on the boom,
    when not finite or beyond forward.max_speed_m_s; taken otherwise."""
    from hop_height.node import PlannerNode

    ctx, add, spin_until = ros
    rail = add(PlannerNode(context=ctx))
    boom = add(PlannerNode(context=ctx, namespace="boom", parameter_overrides=[
        Parameter("forward.enabled", value=True)]))
    client = add(_client(ctx))
    pub = client.create_publisher(Float64, "/hop/target_speed", SETPOINT_QOS)
    assert spin_until(lambda: pub.get_subscription_count() >= 2)
    for value in (math.nan, 5.0, -1.3, 0.5):
        pub.publish(Float64(data=value))
    assert spin_until(lambda: rail.counts["rejected_targets"] == 4 and boom.counts["rejected_targets"] == 3
                      and boom.state.stride.target_m_s == 0.5)
    assert rail.state.stride.target_m_s == 0.0
    pub.publish(Float64(data=-1.2))
    assert spin_until(lambda: boom.state.stride.target_m_s == -1.2)


def test_planner_node_reads_joint_states_best_effort_on_the_wall_clock_and_reliable_in_lockstep(ros):
    """A reliable reader costs the driver acknowledgements (docs/topics.md, "QoS"): the planner's
    queue is best effort unless the sim waits for its tick; both take the driver's reliable
    /joint_states."""
    from rclpy.qos import ReliabilityPolicy

    from hop_height.node import PlannerNode

    ctx, add, spin_until = ros
    wall = add(PlannerNode(context=ctx, namespace="wall"))
    lockstep = add(PlannerNode(context=ctx, namespace="lockstep", parameter_overrides=[
        Parameter("planner.publish_tick", value=True)]))
    client = add(_client(ctx))
    js = client.create_publisher(JointState, "/joint_states", CONTROL_QOS)   # as the driver offers them
    assert spin_until(lambda: js.get_subscription_count() >= 2)
    infos = client.get_subscriptions_info_by_topic("/joint_states")
    readers = {i.node_namespace: i.qos_profile.reliability for i in infos}
    assert readers == {"/wall": ReliabilityPolicy.BEST_EFFORT, "/lockstep": ReliabilityPolicy.RELIABLE}
    model = load_robot_model(CONFIG / "robot.yaml")
    q = inverse_kinematics(model.geometry, 0.45, 0.05)
    t_ns = [1_000_000_000]

    def publish_and_count() -> bool:
        t_ns[0] += 2_000_000
        js.publish(joint_state_to_msg(time_from_ns(t_ns[0]), ["joint1", "joint2"], q, [0.0, 0.0], [0.0, 0.0]))
        return wall.counts["joint_states"] >= 3 and lockstep.counts["joint_states"] >= 3
    assert spin_until(publish_and_count)


def test_planner_node_draws_the_leg_only_while_someone_looks(ros):
    """/hop/leg_markers: nothing is built without a subscriber; with one, a MarkerArray in frame
    world at markers.rate_hz of the joint states' time (not of the wall clock), with the toe where
    the joint angles put it and the spring coloured by the phase."""
    from visualization_msgs.msg import MarkerArray

    from hop_height.leg_markers import PHASE_RGBA
    from hop_height.node import PlannerNode
    from hop_vmc.kinematics import forward_kinematics

    ctx, add, spin_until = ros
    planner = add(PlannerNode(context=ctx, parameter_overrides=[Parameter("markers.rate_hz", value=25.0)]))
    client = add(_client(ctx))
    js = client.create_publisher(JointState, "/joint_states", CONTROL_QOS)
    assert spin_until(lambda: js.get_subscription_count() > 0)
    model = load_robot_model(CONFIG / "robot.yaml")
    q = inverse_kinematics(model.geometry, 0.5, 0.0)
    js.publish(joint_state_to_msg(time_from_ns(1_000_000), ["joint1", "joint2"], q, [0.0, 0.0], [0, 0]))
    assert spin_until(lambda: planner.counts["joint_states"] == 1)
    assert not planner.drawing   # nobody listens: no picture built
    got: list[MarkerArray] = []
    client.create_subscription(MarkerArray, "/hop/leg_markers", got.append, SETPOINT_QOS)
    assert spin_until(lambda: client.count_publishers("/hop/leg_markers") > 0)
    assert spin_until(planner.markers_listened)   # the planner asks again within its period (Listened)
    for k in range(100):   # 0.2 s of joint states, 2 ms apart
        js.publish(joint_state_to_msg(time_from_ns(2_000_000 * (k + 1)), ["joint1", "joint2"], q, [0.0, 0.0], [0, 0]))
        spin_until(lambda: planner.counts["joint_states"] == k + 2, 5.0)
    assert spin_until(lambda: len(got) >= 5, 5.0)
    spin_until(lambda: False, 0.2)
    assert len(got) == 5   # 0.2 s at 25 Hz of the joint states' stamps
    markers = {(m.ns, m.id): m for m in got[-1].markers}
    assert all(m.header.frame_id == "world" for m in got[-1].markers)
    assert {ns for ns, _ in markers} == {"rail", "trunk", "ground", "foot", "spring", "phase", "links"}
    foot, trunk = markers[("foot", 0)].pose.position, markers[("trunk", 0)].pose.position
    toe = forward_kinematics(model.geometry, q)
    assert foot.x == pytest.approx(toe[0]) and foot.z - trunk.z == pytest.approx(toe[1])
    spring = markers[("spring", 0)].color
    assert (spring.r, spring.g, spring.b) == pytest.approx(PHASE_RGBA[planner.state.machine.phase.value][:3])


def test_sim_node_steps_in_lockstep_only_for_the_matching_command(ros):
    from hop_sim.node import SimNode

    ctx, add, spin_until = ros
    sim = add(SimNode(context=ctx, parameter_overrides=[
        Parameter("sim.clock_mode", value="lockstep"), Parameter("sim.lockstep_wait_for_planner", value=False),
        Parameter("sim.lockstep_timeout_s", value=5.0)]))
    client = add(_client(ctx))
    states: list[JointState] = []
    client.create_subscription(JointState, "/joint_states", states.append, CONTROL_QOS)
    cmd = client.create_publisher(Float64MultiArray, "/hop/current_cmd", CONTROL_QOS)
    assert spin_until(lambda: cmd.get_subscription_count() > 0)
    assert sim.time_ns == 0
    cmd.publish(current_cmd_to_msg([1.0, -1.0], time_from_ns(999)))  # answers no state: rejected, no step
    assert spin_until(lambda: sim.counts["bad_commands"] == 1)
    assert sim.time_ns == 0
    cmd.publish(current_cmd_to_msg([1.0, -1.0], time_from_ns(0)))
    assert spin_until(lambda: sim.time_ns == 2_000_000)
    assert spin_until(lambda: any(s.header.stamp.nanosec == 2_000_000 for s in states))
    cmd.publish(current_cmd_to_msg([float("nan"), 0.0], time_from_ns(2_000_000)))
    assert spin_until(lambda: sim.counts["bad_commands"] == 2)
    assert sim.time_ns == 2_000_000  # a bad command does not step the simulator


def test_sim_node_waits_for_a_late_recorder_and_steps_on_without_a_gone_one(ros):
    """A recorder in the graph that has not acked yet (a loaded machine) is waited for past
    sim.lockstep_timeout_s: a step without its ack would be a hole in the bag. A recorder that is
    gone from the graph is not: the sim steps on and counts the miss."""
    from std_msgs.msg import Header

    from hop_sim.node import SimNode
    from hop_vmc.ros_common import RECORD_ACK_TOPIC

    ctx, add, spin_until = ros
    sim = add(SimNode(context=ctx, parameter_overrides=[
        Parameter("sim.clock_mode", value="lockstep"), Parameter("sim.lockstep_wait_for_planner", value=False),
        Parameter("sim.lockstep_wait_for_recorder", value=True), Parameter("sim.lockstep_timeout_s", value=0.05)]))
    client = add(_client(ctx))
    recorder = rclpy.create_node("fake_recorder", context=ctx)
    add(recorder)
    ack = recorder.create_publisher(Header, RECORD_ACK_TOPIC, CONTROL_QOS)
    cmd = client.create_publisher(Float64MultiArray, "/hop/current_cmd", CONTROL_QOS)
    assert spin_until(lambda: cmd.get_subscription_count() > 0 and ack.get_subscription_count() > 0
                      and sim.count_publishers(RECORD_ACK_TOPIC) > 0)
    cmd.publish(current_cmd_to_msg([0.0, 0.0], time_from_ns(0)))
    ack.publish(Header(stamp=time_from_ns(0), frame_id="hop_record"))
    assert spin_until(lambda: sim.time_ns == 2_000_000)   # both answered: one step
    cmd.publish(current_cmd_to_msg([0.0, 0.0], time_from_ns(2_000_000)))   # the recorder is late
    deadline = time.monotonic() + 0.5   # ten times the lockstep timeout
    while time.monotonic() < deadline:
        spin_until(lambda: False, 0.05)
    assert sim.time_ns == 2_000_000 and sim.counts["recorder_misses"] == 0
    recorder.destroy_publisher(ack)   # gone from the graph
    assert spin_until(lambda: sim.time_ns > 2_000_000, 10.0)
    assert sim.counts["recorder_misses"] >= 1


@pytest.mark.parametrize("contact,toe_z,new,expect", [
    (False, 0.30, 0.48, 0.18),    # raised into a hanging foot: lifted until it stands on the top
    (False, 0.30, 0.20, 0.0),     # raised, still under the foot: it lands on it later
    (True, -0.001, 0.48, 0.48),   # standing on the ground as it rises: carried up, sinkage kept
    (True, 0.479, 0.0, 0.0),      # lowered: nothing lifted, the foot leaves it (the stool removed)
])
def test_ground_lift_moves_the_robot_as_a_stool_would(robot_model, contact, toe_z, new, expect):
    from hop_sim.dynamics import flight_state
    from hop_sim.node import ground_lift_m

    state = flight_state(robot_model, np.array([toe_z + 0.5]), 0.5).floats()
    state = type(state)(*(contact if name == "contact" else getattr(state, name)
                          for name in state.__dataclass_fields__))
    old = 0.0 if new > 0.0 else 0.48
    assert ground_lift_m(robot_model, old, new, state) == pytest.approx(expect, abs=1e-9)


def test_sim_node_lifts_the_robot_onto_a_stool_raised_into_its_foot(ros):
    """The robot hangs with its foot 0.3 m above the floor; a 0.48 m stool under it lifts it, the
    foot ends on the top (not 18 cm inside it), and the trunk does not fall through."""
    from hop_sim.node import SimNode

    ctx, add, spin_until = ros
    sim = add(SimNode(context=ctx, parameter_overrides=[
        Parameter("sim.clock_mode", value="lockstep"), Parameter("sim.lockstep_wait_for_planner", value=False),
        Parameter("sim.lockstep_timeout_s", value=5.0)]))
    client = add(_client(ctx))
    ground = client.create_publisher(Float64, "/hop/sim/ground_height", SETPOINT_QOS)
    assert spin_until(lambda: ground.get_subscription_count() > 0)
    p = sim.params
    toe0 = sim.plant_state.z_m - p.plant.geometry.l1_m * math.cos(sim.plant_state.q1_rad) \
        - p.plant.geometry.l2_m * math.cos(sim.plant_state.q2_rad)
    assert toe0 == pytest.approx(0.3, abs=1e-6)
    ground.publish(Float64(data=0.48))
    assert spin_until(lambda: sim.ground.height_m == 0.48)
    toe = sim.plant_state.z_m - p.plant.geometry.l1_m * math.cos(sim.plant_state.q1_rad) \
        - p.plant.geometry.l2_m * math.cos(sim.plant_state.q2_rad)
    assert toe == pytest.approx(0.48, abs=1e-9) and sim.counts["ground_lifts"] == 1


def test_a_node_takes_rt_priority_before_its_ros_arguments(monkeypatch):
    """planner_node --rt-priority N --ros-args ...: the option is taken off and SCHED_FIFO asked
    for (here recorded, not applied: the test process must not become real-time); after
    --ros-args, or without a number, it is not ours."""
    import hop_vmc.realtime as rt

    asked = []
    monkeypatch.setattr(rt, "real_time", lambda priority, who: asked.append((priority, who)) or True)
    assert rt.take_rt_priority(["planner_node", "--rt-priority", "49", "--ros-args", "-p", "a:=1"], "planner_node") \
        == ["planner_node", "--ros-args", "-p", "a:=1"]
    assert asked == [(49, "planner_node")]
    assert rt.take_rt_priority(["planner_node", "--ros-args", "--rt-priority", "3"], "x") \
        == ["planner_node", "--ros-args", "--rt-priority", "3"]
    assert rt.take_rt_priority(["planner_node"], "x") == ["planner_node"] and len(asked) == 1
    with pytest.raises(SystemExit, match="integer"):
        rt.take_rt_priority(["planner_node", "--rt-priority", "high"], "x")


def test_composed_lockstep_hands_each_step_on_by_function_calls(ros):
    """hop-composed's direct hand-off with the sim (SimNode.use_local_loop): the sim steps in
    spin_work() with no command or tick through DDS, sets the composed nodes' clocks to its time,
    the planner's VMC targets reach the VMC by VmcNode.set_target (which refuses one outside the
    limits), and everything is still published for the processes outside."""
    from hop_height.node import PlannerNode
    from hop_sim.node import SimNode
    from hop_vmc.node import VmcNode
    from hop_vmc.vmc import VmcTarget

    ctx, add, spin_until = ros
    vmc = add(VmcNode(context=ctx, joint_states_topic=False))
    planner = add(PlannerNode(context=ctx, samples_topic=False))
    sim = add(SimNode(context=ctx, parameter_overrides=[Parameter("sim.clock_mode", value="lockstep")]))
    planner.use_local_vmc(vmc.take_local_target)
    sim.use_local_loop(vmc.answer, [planner.take_sample], [vmc.get_clock(), planner.get_clock()])
    client = add(_client(ctx))
    stamps: list[int] = []
    commands: list[Float64MultiArray] = []
    phases: list[str] = []
    client.create_subscription(JointState, "/joint_states", lambda m: stamps.append(stamp_ns(m.header.stamp)),
                               CONTROL_QOS)
    client.create_subscription(Float64MultiArray, "/hop/current_cmd", commands.append, CONTROL_QOS)
    client.create_subscription(String, "/hop/phase", lambda m: phases.append(m.data), LATCHED_QOS)
    # nobody in the process takes the loop's commands or ticks through DDS: they came by the calls
    assert sim.count_publishers("/hop/planner/tick") == 0
    assert {i.node_name for i in sim.get_subscriptions_info_by_topic("/hop/current_cmd")} <= {"tester"}
    assert not vmc.set_target(VmcTarget(0.5, 0.0, 1e7, 30.0, 100.0, 4.0))   # stiffer than vmc_limits allow

    # the executor's turns between the sim's batches of steps, as hop_vmc.ros_common.run has them
    assert until(lambda: bool(stamps) and stamps[-1] >= 1_000_000_000, 120.0,
                 lambda: (sim.spin_work(), spin_until(lambda: False, 0.001)))
    # each step once, in order (a reader of depth 1 may miss some), the composed clocks at the sim's
    assert stamps == sorted(set(stamps)) and all(t % 2_000_000 == 0 for t in stamps)
    assert vmc.get_clock().now().nanoseconds == planner.get_clock().now().nanoseconds >= stamps[-1]
    # the drop landed: the planner saw it and its stance target reached the VMC
    assert "touchdown" in phases, phases
    assert any(max(abs(v) for v in m.data) > 1.0 for m in commands)



def test_a_composed_planners_target_copies_are_told_from_anyone_elses_targets():
    """VmcNode's LocalTargets: the copy of a target the composed planner handed over is not applied
    again (it may come after a newer one), a lost copy is passed, anyone else's target is taken."""
    from hop_vmc.node import LocalTargets

    a, b, c = (0.55, 0.0, 1500.0, 0.0, 100.0, 4.0), (0.5, 0.0, 1000.0, 30.0, 100.0, 4.0), (0.6,) * 6
    local = LocalTargets(size=4)
    local.handed(a)
    local.handed(b)
    assert local.is_copy(a)          # a's copy after b was set: not applied again
    assert not local.is_copy(c)      # someone else's
    assert not local.is_copy(a)      # a's copy was had: a second a is someone else's
    local.handed(a)
    local.handed(c)
    assert local.is_copy(c)          # b's and a's copies lost (depth 1): passed
    assert not local.is_copy(b) and not local.is_copy(a)
    for _ in range(10):              # bounded: copies that never come are forgotten
        local.handed(c)
    assert local.is_copy(c) and not local.is_copy(b)
