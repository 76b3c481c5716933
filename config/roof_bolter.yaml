# The built-in roof bolter of calib_ros (the robot 'roof_bolter'), as a description you can edit:
# the Appendix-A chain of the ELGA-RELM paper with its design values (section 3.1) and the joint
# limits of the default machine. Copy it, set the limits (and design values) to your machine's
# own, and pass it to every node (-p robot:=/path/to/it.yaml) and command (--robot).
# SI units: metres and radians. A joint reading within its limits (plus 2 % of the range) is
# always accepted; the joints' order and types are those of Appendix A and cannot change, their
# names can (they are what JointState messages and CSV headers must use).
name: roof_bolter
convention: appendix_a
parameters:        # m: a..h the boom and mast offsets, x6 y6 z6 the measured target on the mast
  a: 0.230
  b: 0.139
  c: 2.180
  d: 0.0
  e: 0.220
  f: -0.191
  g: 0.643
  h: -0.220
  x6: -1.385
  y6: -0.131
  z6: 0.435
joints:
  - {name: boom_swing, type: revolute, limits: [-0.60, 0.60]}        # theta1, rad
  - {name: boom_lift, type: revolute, limits: [-0.60, 0.30]}         # theta2, rad
  - {name: boom_extension, type: prismatic, limits: [0.00, 1.00]}    # d3, m
  - {name: mast_pitch, type: revolute, limits: [-0.80, 0.80]}        # theta4, rad
  - {name: mast_swing, type: revolute, limits: [-0.80, 0.80]}        # theta5, rad
  - {name: mast_roll, type: revolute, limits: [-0.40, 0.40]}         # theta6, rad
