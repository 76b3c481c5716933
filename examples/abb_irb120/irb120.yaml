# ABB IRB120, standard DH (SI units), from the ROS-Industrial URDF of the data set
# (../shared/data/abb-irb120-faro/README.md): its flange positions match the URDF's link_6.
# The measured point is the flange origin; calibrate with --estimate-tool for an SMR on it.
name: abb_irb120
convention: standard_dh
joints:
  - {name: joint_1, type: revolute, a: 0.0, alpha: -1.5707963267948966, d: 0.290,
     theta_offset: 0.0, limits: [-2.87979, 2.87979]}
  - {name: joint_2, type: revolute, a: 0.270, alpha: 0.0, d: 0.0,
     theta_offset: -1.5707963267948966, limits: [-1.91986, 1.91986]}
  - {name: joint_3, type: revolute, a: 0.070, alpha: -1.5707963267948966, d: 0.0,
     theta_offset: 0.0, limits: [-1.91986, 1.22173]}
  - {name: joint_4, type: revolute, a: 0.0, alpha: 1.5707963267948966, d: 0.302,
     theta_offset: 0.0, limits: [-2.79253, 2.79253]}
  - {name: joint_5, type: revolute, a: 0.0, alpha: -1.5707963267948966, d: 0.0,
     theta_offset: 0.0, limits: [-2.09440, 2.09440]}
  - {name: joint_6, type: revolute, a: 0.0, alpha: 0.0, d: 0.072,
     theta_offset: 3.141592653589793, limits: [-6.98132, 6.98132]}
tool: [0.0, 0.0, 0.0]
