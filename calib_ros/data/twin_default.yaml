# The default digital twin of a roof bolter: every field of calib_ros.sim.twin.TwinConfig,
# with its default value. Copy this file, change what you need, and pass it with --config.
# SI units throughout: metres, radians, kilograms, newtons, seconds.

seed: 0                  # seeds the protocol (poses, order, scatter, noise) and 'random' geometry

# --- geometry -------------------------------------------------------------------------------
geometry: paper          # 'paper': the identified values of the paper's Table 1 as the truth;
                         # 'random': design values + N(0, geometry_std) on a..h, from the seed
geometry_std: 0.03       # m, for geometry: random
true_parameters: []      # or 11 values a, b, c, d, e, f, g, h, x6, y6, z6 (m): overrides geometry

# --- gravity: the 2000 kg mast on a telescopic boom -----------------------------------------
mast_mass: 2000.0        # kg, centre of mass halfway between the mast-swing joint and the mast end
boom_mass: 900.0         # kg, centre of mass halfway along the boom
lift_stiffness: 2.0e+7   # N m/rad, lift cylinder as a torsional spring about the boom-lift axis
pitch_stiffness: 5.0e+6  # N m/rad, mast-pitch cylinder
roll_stiffness: 5.0e+6   # N m/rad, mast-roll actuator
boom_bending_stiffness: 2.5e+7   # N m^2, EI of the boom as a cantilever of its extended length

# --- joint sensors: reading = scale * actual + offset, rounded to the resolution ------------
# order: boom_swing, boom_lift, boom_extension, mast_pitch, mast_swing, mast_roll
sensor_offset: [-0.004, 0.006, -0.008, -0.005, 0.003, -0.003]   # rad, m
sensor_scale: [1.0, 1.005, 1.012, 0.996, 1.0, 1.0]
sensor_resolution: [1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4]  # rad, m; 0: not quantized

# --- unpredictable from the readings: the irreducible floor (with the quantization) ----------
backlash: [0.0015, 0.0010, 0.0, 0.0015, 0.0015, 0.0010]  # rad, full clearance (extension ignored)
# Non-geometric errors that no kinematic model absorbs (off here; see twin_nongeometric.yaml):
extension_periodic_error: [0.0, 0.2]  # m amplitude, m period: a periodic extension-sensor error
boom_torsion_compliance: 0.0  # rad per N m of the mast's weight about the boom axis
tracker_noise_std: 5.0e-5    # m per axis (a +-0.1 mm class laser tracker)

# --- acquisition protocol (paper, section 5.1) ------------------------------------------------
n_poses: 80              # poses spread over the workspace (Latin hypercube)
repeats: 6               # passes over all poses, each in a new random order (480 samples)
n_train: 300             # samples used for training ...
n_test: 60               # ... and for testing (360 of the 480, as the paper)
split: sample            # 'sample': random samples; 'pose': whole poses held out (n_* multiples
                         # of repeats: 50 train poses, 10 test poses)
workspace:               # sampling box per joint (within the joint limits), rad and m
  - [-0.45, 0.45]        # boom_swing
  - [-0.45, 0.10]        # boom_lift (negative lifts the boom)
  - [0.05, 0.90]         # boom_extension
  - [-0.25, 0.55]        # mast_pitch
  - [-0.50, 0.50]        # mast_swing
  - [-0.25, 0.25]        # mast_roll
positioning_std: [0.003, 0.003, 0.003, 0.003, 0.003, 0.003]  # hydraulic repeatability per visit
seconds_per_pose: 12.0   # move, settle and dwell: spacing of the sample stamps
