<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>calib_ros</name>
  <version>0.1.0</version>
  <description>
    Calibration of heavy-duty hydraulic arms (the boom-and-mast arm of a coal-mine roof bolter)
    from laser-tracker measurements: Appendix-A kinematics, a digital twin, ELGA geometric
    identification and RELM residual compensation, as a ROS-free numerical core with ROS 2 nodes.
  </description>
  <maintainer email="maintainers@calib-ros.invalid">calib_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Only keys that rosdep resolves for ubuntu:noble (test_rosdep checks them with the real
       rosdep against the rosdep database and the Jazzy distribution). threadpoolctl comes with
       python3-sklearn, which depends on it. -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-sklearn</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-can</exec_depend>
  <!-- The machine's CAN descriptions, from pip: DBC files (cantools), CANopen EDS files. -->
  <exec_depend>python3-cantools-pip</exec_depend>
  <exec_depend>canopen-pip</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- The bag libraries, from pip: rosbags, and mcap (with zstandard) under mcap-ros2-support. -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <!-- launch/urdf_calibration.launch.py runs the robot's URDF or xacro file through xacro. -->
  <exec_depend>xacro</exec_depend>

  <test_depend>ament_copyright</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-xdist</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-pandas</test_depend>
  <!-- bench_elga's DEAP baseline, which test_bench_scripts runs. -->
  <test_depend>python-deap-pip</test_depend>
  <!-- python-can's udp_multicast interface, which test_ros_can runs across processes. -->
  <test_depend>python3-msgpack</test_depend>
  <test_depend>python3-colcon-common-extensions</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
