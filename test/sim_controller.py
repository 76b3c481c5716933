# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
A simulated arm controller for the tests, as unlike the twin's perfect follower as a real one.

It takes ``trajectory_msgs/JointTrajectory`` on ``joint_trajectory_controller/joint_trajectory``
(the last point of each: target and time from start) and publishes ``joint_states`` at
``--rate``: the reference ramps to the target over the trajectory's time, as ros2_control's
joint trajectory controller interpolates; each joint follows it with a first-order lag of
``--lag`` s, and at the ramp's end it overshoots by ``--overshoot`` of the move, which decays
with the same lag; the readings carry Gaussian noise of ``--noise`` (rad or m). It counts the
trajectories received and logs one line each (``trajectory N``).

Run: ``python test/sim_controller.py --robot roof_bolter [--start J,J,...]``.
"""

import argparse
import math
import time

import numpy as np


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--robot', default='roof_bolter')
    parser.add_argument('--start', default='', help='joint values to start at (default: mid)')
    parser.add_argument('--rate', type=float, default=100.0)
    parser.add_argument('--lag', type=float, default=0.15)
    parser.add_argument('--overshoot', type=float, default=0.02)
    parser.add_argument('--noise', type=float, default=2e-5)
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args(argv)

    import rclpy
    from calib_ros.kinematics.robot import load_robot
    from calib_ros.ros.wire import qos
    from calib_ros.ros.wire.conversions import array_to_joint_state
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    robot = load_robot(args.robot)
    names = list(robot.joint_names)
    limits = np.asarray(robot.joint_limits, dtype=float)
    position = np.array([float(v) for v in args.start.split(',')]) if args.start else \
        limits.mean(axis=1)
    rng = np.random.default_rng(args.seed)
    state = {'from': position.copy(), 'to': position.copy(), 't0': time.monotonic(),
             'duration': 0.0, 'count': 0}

    rclpy.init()
    node = rclpy.create_node('sim_controller')
    publisher = node.create_publisher(JointState, 'joint_states', qos.SENSOR_OUTPUT)

    def on_trajectory(msg):
        if not msg.points:
            return
        order = [list(msg.joint_names).index(name) for name in names]
        point = msg.points[-1]
        duration = point.time_from_start.sec + 1e-9 * point.time_from_start.nanosec
        state.update({'from': reference(time.monotonic()), 't0': time.monotonic(),
                      'to': np.array([point.positions[i] for i in order]),
                      'duration': duration})
        state['count'] += 1
        node.get_logger().info(f'trajectory {state["count"]}: {state["duration"]:.2f} s')

    def reference(now):
        elapsed = now - state['t0']
        share = 1.0 if state['duration'] <= 0 else min(1.0, elapsed / state['duration'])
        ramp = state['from'] + share * (state['to'] - state['from'])
        past = now - state['t0'] - state['duration']
        if past > 0:   # the overshoot beyond the target, decaying
            ramp = ramp + args.overshoot * (state['to'] - state['from']) * \
                (past / args.lag) * math.exp(1.0 - past / args.lag)
        return ramp

    node.create_subscription(JointTrajectory, 'joint_trajectory_controller/joint_trajectory',
                             on_trajectory, qos.COMMAND)
    step = 1.0 / args.rate

    def tick():
        nonlocal position
        position = position + (reference(time.monotonic()) - position) * (
            1.0 - math.exp(-step / args.lag))
        reading = position + rng.normal(0.0, args.noise, position.shape)
        publisher.publish(array_to_joint_state(node.get_clock().now().nanoseconds, reading,
                                               names))
    node.create_timer(step, tick)
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
