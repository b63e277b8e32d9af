"""The generated messages: importable next to the hand-written package, and on the wire.

The round trip compares with the values the publisher process computed from the same closed
form, exactly: float64 fields cross the middleware bit for bit.
"""

import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.requires_ros

MESSAGES = ('SleeperForces', 'GeophoneArray', 'OctaveBands', 'PassBy', 'VibrationMetrics',
            'Assessment', 'TrackEvent', 'SensorRaw', 'SensorInfo', 'ChannelResponse',
            'SensorFaults', 'InstrumentFault', 'DasStrainRate', 'MonitorInterval',
            'MonitorTransient', 'MonitorSoh', 'MonitorAlarm')

# Publisher process: a transient-local PassBy first (a late-joining subscriber must still get
# it), then, once the subscriber is matched, N_BLOCKS SleeperForces blocks whose forces are
# 1000*seq + k/8 (exact in binary), then it waits for the parent to close its stdin.
PUBLISHER = r'''
import array, select, sys, time
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from railvib_ros.msg import PassBy, SleeperForces

n_blocks, n_values = int(sys.argv[1]), int(sys.argv[2])
rclpy.init()
node = rclpy.create_node('railvib_test_publisher')
latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
stream = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
pass_by_pub = node.create_publisher(PassBy, 'railvib_test/pass_by', latched)
forces_pub = node.create_publisher(SleeperForces, 'railvib_test/sleeper_forces', stream)
pass_by = PassBy(id=7, vehicle='passenger', speed=25.0, excitation='total', seed=3)
pass_by.axle_loads = array.array('d', [1.0e5, 1.1e5])
pass_by.end_time.sec = 12
pass_by.end_time.nanosec = 500000000
pass_by_pub.publish(pass_by)
deadline = time.monotonic() + 30.0
while forces_pub.get_subscription_count() == 0 and time.monotonic() < deadline:
    time.sleep(0.02)
if forces_pub.get_subscription_count() == 0:
    sys.exit('no subscriber matched within 30 s')
for seq in range(n_blocks):
    msg = SleeperForces(pass_by_id=7, sequence=seq, last=(seq == n_blocks - 1),
                        sample_rate=1000.0, n_samples=n_values)
    msg.header.frame_id = 'track'
    msg.header.stamp.sec = seq
    msg.forces = array.array('d', [1000.0 * seq + k / 8.0 for k in range(n_values)])
    forces_pub.publish(msg)
print('published', flush=True)
select.select([sys.stdin], [], [], 30.0)
node.destroy_node()
rclpy.try_shutdown()
'''


def test_messages_import_from_installed_package():
    """All message classes import from railvib_ros.msg, inside the hand-written package."""
    import railvib_ros
    import railvib_ros.msg as msg

    assert railvib_ros.__version__ == '0.1.0'  # the hand-written __init__.py, not the empty one
    assert Path(msg.__file__).parent.parent == Path(railvib_ros.__file__).parent
    for name in MESSAGES:
        cls = getattr(msg, name)
        assert cls.__module__.startswith('railvib_ros.msg.')
        cls()  # typesupport extension loads


def test_message_fields_and_types():
    """Field names others code against, and the nested std_msgs/builtin_interfaces types."""
    from builtin_interfaces.msg import Time
    from std_msgs.msg import Header

    from railvib_ros.msg import GeophoneArray, PassBy, SleeperForces

    forces = SleeperForces()
    assert isinstance(forces.header, Header)
    for field in ('pass_by_id', 'sequence', 'last', 'sample_rate', 'n_samples', 'sleeper_x',
                  'load_offsets', 'forces'):
        assert hasattr(forces, field), field
    assert isinstance(PassBy().start_time, Time)
    geo = GeophoneArray(receiver_names=['r1', 'r2'])
    assert list(geo.receiver_names) == ['r1', 'r2']
    checked = SleeperForces(check_fields=True)
    with pytest.raises(AssertionError):
        checked.sequence = -1  # uint32 range, checked by the generated setter


def test_publish_subscribe_across_processes(ros_env, ros_domain_id, tmp_path):
    """A second process publishes; this one receives every block, in order, bit-exact."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from railvib_ros.msg import PassBy, SleeperForces

    n_blocks, n_values = 50, 1200
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    proc = None
    try:
        node = rclpy.create_node('railvib_test_subscriber', context=context)
        blocks, pass_bys = [], []
        stream = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(SleeperForces, 'railvib_test/sleeper_forces', blocks.append,
                                 stream)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        proc = subprocess.Popen(
            [sys.executable, '-c', PUBLISHER, str(n_blocks), str(n_values)], env=ros_env,
            cwd=tmp_path, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 60.0
        while len(blocks) < n_blocks and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            if proc.poll() is not None and proc.returncode != 0:
                break
        # Late joiner: subscribe to the transient-local PassBy only now.
        node.create_subscription(PassBy, 'railvib_test/pass_by', pass_bys.append, latched)
        while not pass_bys and time.monotonic() < deadline and proc.returncode in (None, 0):
            executor.spin_once(timeout_sec=0.05)
        out, err = proc.communicate(input='', timeout=30)
        assert proc.returncode == 0, f'publisher failed:\n{out}\n{err}'
        assert [b.sequence for b in blocks] == list(range(n_blocks))
        for block in blocks:
            expected = [1000.0 * block.sequence + k / 8.0 for k in range(n_values)]
            assert list(block.forces) == expected
            assert block.header.frame_id == 'track'
            assert block.header.stamp.sec == block.sequence
        assert blocks[-1].last and not blocks[0].last
        assert len(pass_bys) == 1
        pass_by = pass_bys[0]
        assert (pass_by.id, pass_by.vehicle, pass_by.seed) == (7, 'passenger', 3)
        assert list(pass_by.axle_loads) == [1.0e5, 1.1e5]
        assert (pass_by.end_time.sec, pass_by.end_time.nanosec) == (12, 500000000)
        executor.shutdown()
        node.destroy_node()
    finally:
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
        rclpy.try_shutdown(context=context)
