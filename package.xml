<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>twbmr_ros</name>
  <version>0.1.0</version>
  <description>
    Simulator and balancing controller for a two-wheeled inverted-pendulum mobile robot with the
    exact 3-DOF dynamics of Kim and Kwon (IJCAS 2015).
  </description>
  <maintainer email="maintainers@twbmr-ros.org">twbmr_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <!-- The ROS 2 simulation standard the simulator serves (ros-jazzy-simulation-interfaces);
       without it the simulator runs on without those services. -->
  <depend>simulation_interfaces</depend>
  <!-- To see the robot: robot_state_publisher for the body and wheel frames, rviz2 with
       config/twbmr.rviz (see the README). -->
  <exec_depend>robot_state_publisher</exec_depend>
  <exec_depend>rviz2</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- Optional, for the Gymnasium environments (twbmr_ros.gym) only: gymnasium 1.x.  Not
       declared: we know of no apt rosdep key for it on Ubuntu 24.04 (no python3-gymnasium
       package in noble); install it with pip (setup.py extra 'gym', or the pin in
       requirements-ros.txt).  The nodes never import it.  Its RecordVideo wrapper needs
       moviepy 2.x (extra 'gym'; Ubuntu 24.04's python3-moviepy is 1.0, which Gymnasium 1.x
       does not take), not declared either. -->
  <!-- Optional, for the view page (twbmr_ros/view, ros2 run twbmr_ros view) only: viser and
       yourdfpy, and selenium for its browser tests.  Not declared: no rosdep key for them
       (pip install twbmr_ros[view], or the pins in requirements-ros.txt); the nodes never
       import them, and without them view exits 2 with the install line. -->
  <!-- Optional: the compiled batch kernel of the sweeps (backend numba, twbmr_ros/core/simulator/kernel.py);
       the nodes never import it and the batch engine falls back to numpy without it.
       rosdep key python3-numba (Debian/Ubuntu python3-numba). -->
  <exec_depend>python3-numba</exec_depend>
  <!-- Optional: sweep on Dask (twbmr_ros/apps/sweep_cluster.py: the sweep's options workers
       N > 0 or scheduler); sweep runs in-process without it and the nodes never import it.  Debian
       and Ubuntu package it as python3-dask and python3-distributed (2023.12 on Ubuntu 24.04),
       but we could not confirm rosdep keys for them, so they are not declared: install with
       apt (python3-distributed) or pip (setup.py extra 'dask', or the pins in
       requirements-ros.txt). -->
  <!-- Optional: the benchmark's CPU times of the processes (twbmr_ros/apps/processes.py,
       psutil); the nodes never import it, nor do the in-process figures.  rosdep key
       python3-psutil (setup.py extra 'bench'). -->
  <exec_depend>python3-psutil</exec_depend>
  <!-- Optional: sweep's progress bar on a terminal (twbmr_ros/apps/sweep_cluster.py, tqdm);
       without it sweep prints its progress lines.  rosdep key python3-tqdm (setup.py extra
       'progress'). -->
  <exec_depend>python3-tqdm</exec_depend>

  <test_depend>action_msgs</test_depend>
  <test_depend>ament_copyright</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-sympy</test_depend>
  <test_depend>urdfdom_py</test_depend>
  <test_depend>unique_identifier_msgs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
