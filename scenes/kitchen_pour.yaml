# The pick-and-pour task in the Franka Kitchen: every physical constant and randomisation range lives here.
# Units: metres, kilograms, seconds; angles in radians unless the key or its section says degrees (the reader
# converts those once). Colours are RGB in [0, 1]. Ranges are [low, high] (uniform). Every key is required and
# checked, an unknown one is an error; commands that build a scene take `--config FILE` and
# `--set key.path=value` (docs/scene.md).

kitchen:
  # Located inside the installed gymnasium-robotics wheel (never copied into this repository).
  package: gymnasium_robotics
  model: envs/assets/kitchen_franka/kitchen_assets/kitchen_env_model.xml
  remove_bodies: [kettle]          # the stock kettle would sit in the workspace
  # The stock <quality shadowsize="4096" offsamples="8"/> costs ~0.6 s per RGB frame on llvmpipe.
  shadowsize: 1024
  offsamples: 0
  offscreen_size: [1280, 960]

# MuJoCo solver options, set on top of the kitchen MJCF's (which keeps MuJoCo's defaults).
physics:
  # Newton factorises a dense Hessian over all ~290 dofs (the 40 free particles make 240 of them) every step;
  # CG needs only matrix-vector products and, with the liquid at rest, converges in the same single iteration.
  solver: CG
  iterations: 100
  tolerance: 1.0e-8
  ls_iterations: 50
  # MuJoCo's soft friction lets a held object creep: with pyramidal cones and impratio 1 the bottle slides 8-20 mm
  # down the fingers during every transport (at the kitchen MJCF's grip, ~16 N per finger, friction 1, weight
  # 1.5 N; the doubled grip of robot.finger_grip_gain holds a jar within 3 mm for 6 s, tests/test_control.py,
  # though a jar whose body narrows above the fingers can still be squeezed out in a long pour). Elliptic cones
  # with impratio 10 stop the creep (< 2 mm), but the pour geometry was tuned with it: then 3 of 12 episodes
  # spill. Kept as measured until the pour is retuned without creep. A bottle contact solimp of
  # [0.99, 0.999, ...] halves the creep and saves two oracle episodes of 200, but over those 200 it
  # spilled 3 others (learned 41, 199; oracle 70) and poured less on average: it too needs the pour retuned.
  cone: pyramidal
  impratio: 1.0
  # Islands of bodies that stay slower than this (m/s) fall asleep until an awake body touches them: the bottle
  # and its liquid while the arm approaches, the poured liquid once it rests, spilled spheres that would slide on
  # the frictionless counter for ever. The arm (actuated) never sleeps, nor anything it holds. Poured into a
  # container, a few frictionless spheres slide about its floor at 0.01-0.04 m/s for 10 s and more and keep the
  # whole container awake (through the untilt, return and place: 2 s of physics); 0.03 m/s, below the
  # 0.05 at which the liquid metrics count a sphere as landed, lets it sleep after the untilt. null keeps
  # everything awake.
  sleep_tolerance: 0.03
  # The timestep (s) of the phases in which the liquid does not flow (control.phases.PHASE_SIMULATION, quiet: the
  # approach; the verify lift, lift and transport, the liquid riding in the held bottle; the untilt, return,
  # place and retreat after the flow has stopped); the grasp, tilt and hold keep the MJCF's 0.002. Those phases
  # are four fifths of an episode's simulated time but hold only the arm, what it carries and liquid at rest.
  # MuJoCo keeps a contact's time constant at least twice the timestep, so the held bottle's contacts are softer
  # (8 ms) while they last: the bottle creeps a little further down the fingers in the carry (0-0.8 mm more than
  # at 2 ms), which can change a pour by a sphere. null keeps the MJCF's timestep throughout.
  quiet_timestep: 0.004

robot:
  base_position: [0.0, 0.0, 1.8]   # panda0_link0 in the world frame (from the kitchen MJCF)
  # Arm joints 1-7 then the two finger joints (finger 0.04 = open, 0.0 = closed).
  home_qpos: [1.0, -1.0, 0.0, -2.6, 0.0, 1.9, 0.785, 0.04, 0.04]   # arm swung out of the camera's view
  # Real Franka controllers compensate gravity; MuJoCo's body gravcomp does it for the arm links.
  gravity_compensation: true
  tool_site: end_effector
  finger_open_width: 0.08
  # Names in the kitchen MJCF (gymnasium-robotics' Franka Kitchen), for the simulator and the controller alike.
  arm_joints: ["robot:panda0_joint1", "robot:panda0_joint2", "robot:panda0_joint3", "robot:panda0_joint4",
               "robot:panda0_joint5", "robot:panda0_joint6", "robot:panda0_joint7"]
  finger_joints: ["robot:panda0_finger_joint1", "robot:panda0_finger_joint2"]
  arm_actuators: [panda0_joint1, panda0_joint2, panda0_joint3, panda0_joint4, panda0_joint5, panda0_joint6,
                  panda0_joint7]
  finger_actuators: [r_gripper_finger_joint, l_gripper_finger_joint]
  # Position gain of each finger actuator (N/m): closed on a body the fingers squeeze it with gain x half its
  # width. The kitchen MJCF's 500 gives ~16 N per finger on a 6.5 cm bottle, and under pyramidal cones a bellied
  # jar held that loosely creeps 2-3 mm/s down the fingers until they reach its shoulder and it drops (learned
  # jar in two of the learned evaluation's episodes). 1000 gives ~33 N per finger, 66 N in all: within the Franka Hand's 70 N continuous force.
  finger_grip_gain: 1000.0
  hand_body: panda0_link7          # carries the tool site, the fingers and the wrist camera
  finger_bodies: [panda0_leftfinger, panda0_rightfinger]
  base_body: panda0_link0
  link_prefix: panda0_             # every body of the arm
  velocity_limits: [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]   # rad/s, Franka's datasheet
  # The finger pads (capsules) span about -0.01 .. +0.043 m along the tool z axis; their middle:
  pad_centre_depth: 0.025
  # The height over which the pads grip a body: they touch this far above and below the grasp height (target
  # estimation's straightness test, the controller's narrowing test of a raised grasp).
  finger_pad_half_height: 0.01

workspace:
  # The flat stove top in front of the robot (oven collision box top at z = 1.618).
  surface_height: 1.618
  x_range: [-0.42, 0.42]
  y_range: [0.32, 0.74]
  # The source's and the target's centres must also lie inside this annulus around the robot base (xy distance).
  reach_radius: [0.36, 0.70]
  min_clearance: 0.03              # gap between object footprints (m)
  # The put-away's tool keeps this gap (m) from the bottle's footprint: the open hand, 20 cm across its closing
  # direction, comes down over the handle with its body up to 10 cm to each side, and the bottle is the one
  # object taller than the hand's fingers (beside it the IK stops 9-40 mm short of the pose above the handle).
  tool_bottle_clearance: 0.11
  max_placement_tries: 200         # per object
  layout_restarts: 30              # fresh source + target pairs before giving up

camera:
  name: scene_camera
  width: 640
  height: 480
  fovy_deg: 45.0
  position: [0.45, 0.0, 2.4]       # a head camera above and to the right of the robot base
  look_at: [-0.02, 0.52, 1.62]
  position_jitter: 0.03            # uniform per axis (m)
  look_at_jitter: 0.03
  wrist_camera: true               # also mount a camera on the hand (robot.hand_body):
  wrist_camera_position: [0.0, -0.06, 0.13]   # behind the fingers, in the hand's frame
  wrist_camera_xyaxes: [1.0, 0.0, 0.0, 0.0, -1.0, 0.0]   # looking along the tool's approach axis (+z of the hand)
  wrist_camera_fovy_deg: 70.0

lighting:
  directional_diffuse: [0.22, 0.42]   # each of the kitchen's directional lights
  headlight_ambient: [0.05, 0.2]

liquid:
  particle_count: 40
  particle_radius: 0.005
  particle_mass: 0.0005           # water-filled sphere of 5 mm radius
  # Frictionless contacts (condim 1, taking precedence over the other geom's through priority): liquid-like,
  # and ~3.5x faster physics than condim 3 with ~130 resting contacts.
  particle_condim: 1
  particle_friction: [0.05, 0.005, 0.0001]
  particle_rgba: [0.25, 0.55, 0.95, 1.0]
  spawn_gap: 0.0006                # clearance between spawned spheres and walls
  # Stiff contacts (time constant 2 x timestep) on the particles and on every task object: with MuJoCo's default
  # 0.02 s a 5 mm sphere falling at 1.5 m/s sinks through a 5 mm floor before the contact pushes it back.
  solref: [0.004, 1.0]
  settle_time: 0.3                 # s of physics run by reset() so that the scene starts at rest
  # From the fingers' closing to the tilt (grasp, verify, lift, look, transport: control.phases.LiquidMode.RIDE),
  # while the bottle stays within metrics.bottle_upright_max_tilt of upright, the liquid moves rigidly with it
  # and its weight hangs on it (sim/liquid_ride.py): its ~140 contacts made those phases cost 3-15x the arm's
  # physics. false simulates the liquid throughout.
  ride_while_still: true
  # The ride carries on into the tilt until the bottle is this far from upright (rad; 0.8 = 46 deg; 0 ends it
  # as the tilt begins): below it the liquid only shifts within the bottle's bottom (the first sphere leaves the
  # mouth at 100-110 deg), while its sloshing there cost as much as the pour itself, a third of the
  # tilt's physics. Released, it slides to the low side within a few tenths of a second.
  ride_into_tilt: 0.8
  # From the untilt on (untilt, return, place, retreat: control.phases.LiquidMode.REST), at the start of each
  # phase, the particles that can no longer leave the target (inside it, too slow to rise to its rim) ride with
  # it, and those trapped in the upright bottle with the bottle (KitchenSim.rest_liquid): frictionless spheres
  # slide about a container's floor for 10 s and more and kept it and its liquid awake, 25-40% of those phases'
  # physics. The rest is simulated. false simulates it all.
  rest_after_pour: true

# Target estimation from the perceived masks and depth (perception/geometry.py GeometryParams): metres unless
# said.
geometry:
  grasp_height_fraction: 0.5       # preferred grasp height, of the body (bottom to shoulder top)
  # The fingers' height above the counter (the base): below about 5.2 cm the hand's underside comes within the
  # IK's collision margin of the counter, and a learned base a few mm low takes a grasp there (at 6 cm, 4 of 32
  # learned jar grasps of 100 episodes were refused by 3-6 mm).
  min_grasp_height: 0.065
  # The fingers stay this far below the top of the wrap-grasp region (the shoulder): for the grasp perception
  # chooses and for the controller's raised grasps.
  grasp_top_margin: 0.02
  gripper_max_width: 0.07          # widest body the open fingers (8 cm) close on with clearance to spare
  profile_slice: 0.005             # height of one slice of the measured body profile
  profile_min_points: 12           # points a slice needs to give a radius
  grasp_straightness_tolerance: 0.0005   # radius spread over the pads within this of the best counts
  neck_height_prior: 0.035         # mouth above the wrap-grasp top when the neck is not seen
  neck_min_points: 10              # neck points near the axis that measure the mouth instead of the prior
  neck_top_percentile: 99.0        # the mouth's height: this percentile of those points' heights
  neck_radius_percentile: 90.0     # the neck's outer radius: this percentile of their distances to the axis
  # The mouth's height above the rim at full tilt (the pour point). The stream leaves the mouth with the speed
  # it gained along the neck and drifts sideways as it falls: from 5 cm a long-necked flask overshot cups in 4
  # of 5 oracle episodes, from 3 cm in none.
  pour_mouth_clearance: 0.03
  wall_thickness_prior: 0.005      # container wall: fitted mid-wall radius minus half of it
  rim_band: 0.012                  # top band of a container used for the opening fit
  rim_profile_band: 0.004          # top of the rim band whose radius profile gives the opening's axis and radius
  rim_slice: 0.002                 # height of one slice of that profile
  # An opening fitted wider than this (m; the widest container, a pan, is 12 cm), or centred farther than this
  # from its rim points, is a degenerate fit, not a container: a learned pan's rim band once put its axis 93 km
  # away.
  max_opening_radius: 0.2
  # Points farther than radius + this from the fitted bottle axis are not the bottle's (for its base and
  # shoulder, and for its neighbours' obstacles).
  bottle_axis_margin: 0.01
  # A neighbour's points within the container's outer radius + this of its axis are the container's (its own
  # obstacle already covers them).
  container_axis_margin: 0.01
  # A region's lowest and highest points are this percentile and 100 minus it: stray pixels at a mask's edge
  # (depth of the surface behind) would otherwise set a bottle's base or a rim's height.
  extreme_percentile: 0.5
  body_band_base_margin: 0.01      # the body's first circle is fitted above the base's rounded rim by this
  body_band_shoulder_margin: 0.035 # and below the shoulder, where the body narrows to the neck, by this
  # The bottle's base is the counter measured around it (pixels 4-12 from its mask, free of every object's mask,
  # beyond the mask's blurred edge) when its lowest wrap-grasp points lie within 3 cm of that: a learned mask
  # often stops short of the base (1.5 cm high: the grasp slipped in the tilt) or takes a few counter
  # pixels below it.
  surface_ring_px: [4, 12]
  base_surface_max_gap: 0.03
  surface_max_spread: 0.01         # ring points farther than this from their median height are not the counter
  # A neighbour's points less than this above the counter are the counter: a learned mask pasted into its box
  # takes counter pixels around a tool, which widened hammer obstacles from 4.5 to 9.5 cm across the bottle's
  # approach (ik_infeasible).
  obstacle_surface_margin: 0.005
  # Points beyond median + this many robust sigmas (MADs) of their distances to the median point are strays: the
  # bottle's regions, then a container's and a neighbour's.
  bottle_outlier_mads: 4.0
  outlier_mads: 5.0
  obstacle_radius_percentile: 99.0 # a round obstacle's radius: this percentile of its points' distances
  # The closed loop's wrist camera measures the bottle again from the approach's first pose, without a mask: the
  # points of its body band within remeasure_gate beyond the body's radius of the axis the scene camera gave
  # (a bottle that slid 3 cm is still inside), fitted with the body's measured profile. A fit whose median
  # residual exceeds remeasure_max_residual saw something else (a neighbour, the hand) and is not used.
  remeasure_gate: 0.05
  remeasure_max_residual: 0.003
  remeasure_grid_step: 0.005       # spacing of the grid of axes that fit starts from (Gauss-Newton alone can lock
                                   # onto a wrong circle when the bottle slid by more than its radius)
  remeasure_grid_sample: 1500      # points (a seeded subsample, to bound the search's cost) that score each axis
  # The closed loop's look before the pour renders the scene camera's depth first: when the container's pixels
  # of the perception that gave the targets (its mask) still measure their depth within `tolerance`, at least
  # `min_same` of them, and at most `max_changed` of them moved otherwise, the container has not moved and its
  # targets stand without a new perception (for the learned one, no RGB image and no network call: a third of
  # its perception time). Pixels nearer by more than `occluder_gap` see the arm or the bottle in front of it.
  # A slide of 5 mm changes the silhouette and the walls of every container; the renderer is deterministic, so an
  # undisturbed container's pixels measure exactly what they did, and noisy depth gets a new perception.
  container_unchanged:
    tolerance: 0.002
    occluder_gap: 0.03
    min_same: 0.5
    max_changed: 0.01

# The pick-and-pour's tuning (control/sequencer_params.py), one group per stage: distances m, speeds m/s,
# times s, angles degrees (ready_q: joint angles, rad).
sequencer:
  episode_time_limit: 45.0         # of simulated time
  approach:
    # A nominal arm configuration with the tool horizontal, pointing along +y, fingers closing along x, at about
    # (0, 0.45, 1.85) m: the posture target and the IK seed, turned about joint 1 towards the bottle.
    ready_q: [1.08, 1.5, -0.54, -2.19, -2.3, 0.12, 0.73]
    pregrasp_distance: 0.07        # behind the grasp along the approach
    pregrasp_lift: 0.07            # above the grasp height (the last approach leg is diagonal)
    pregrasp_high_lift: 0.08       # the first approach pose, above the pregrasp
    speed: 0.15                    # pregrasp_high -> pregrasp
    # Approach pitches (tool axis below horizontal), tried in order: a close bottle needs a pitched approach so
    # that the wrist stays clear of the robot's own base.
    pitches: [0.0, 20.0, 35.0]
    # Approach yaw offsets from the radial base -> bottle direction, tried for each pitch: swinging the approach
    # sideways moves the wrist away from the robot's base for bottles close to it (0.5 and 0.8 rad, exactly).
    yaws: [0.0, 28.64788975654116, -28.64788975654116, 45.83662361046586, -45.83662361046586]
  grasp:
    speed: 0.08                    # pregrasp -> grasp, the fingers sliding round the bottle
    settle: 0.4                    # at the grasp before the fingers close
    # Grasp heights above the one perception chose (m), each tried with every pitch and yaw once no plan at the
    # lower ones is feasible: a neighbour lower than the bottle (a hammer's head beside it) can block every
    # approach at the chosen height. A raise that brings the fingers within geometry.grasp_top_margin of the top
    # of the body (the shoulder) is not tried.
    raises: [0.0, 0.025, 0.05]
    # A raised grasp is tried only where the measured body narrows upwards by at most this (m of radius) over the
    # finger pads' height (their centre +- robot.finger_pad_half_height): the squeeze
    # on a body that narrows above the fingers pushes it down through them. A round flask raised 2.5 cm above its
    # chosen grasp narrows by 4.8-4.9 mm there and slid 2.8 cm down the fingers in the transport, its base knocking
    # the cup over (1.00 spilled); straight bodies narrow by 0.0-0.1 mm.
    raise_max_narrowing: 0.002
    # Picking up (closed loop): at most `attempts` tries, each ending with a short lift of verify_lift that the
    # bottle must follow; a failed one opens the hand, backs off, looks again and takes the next plan. The open
    # loop (`--closed-loop off`) makes one attempt without the lift check.
    attempts: 3
    verify_lift: 0.02
  carry:
    lift_clearance: 0.05           # of the bottle's bottom above the tallest obstacle while carrying
    lift_speed: 0.15
    pour_start_clearance: 0.03     # between the bottle's bottom and the rim when the tilt begins
    pour_start_speed: 0.15
    pour_start_settle: 0.5
  pour:
    angle: 140.0                   # 130 leaves a few particles in the shoulder
    # The tilting bottle: its parts beyond the opening stay tilt_clearance above the rim and any object near the
    # container; parts within rim_margin of the opening's edge (horizontally) count as beyond it; its measured
    # radii are padded by radius_margin.
    tilt_clearance: 0.02
    rim_margin: 0.01
    radius_margin: 0.005
    raise_steps: [0.0, 0.02, 0.04, 0.06]   # raises of the pour point tried when the full tilt is not reachable
    # The hand's yaw at the pour start from the radial robot base -> container direction, tried in order:
    # the tilt axis turns with the hand, so each yaw swings the bottle's body out over another side of the
    # container (at -90 towards or away from the robot). A later yaw is tried only for the pick-up plans
    # whose pour found no reachable, clear tilt at the earlier ones. Only the radial pour is on: with the hand
    # turned, the tilt passes where the arm must turn fast, the arm falls behind the path (into a cup,
    # turned 30 deg: 50 mm mid-tilt, as the velocity-limited IK of the rehearsal does) and the stream misses a
    # cup (oracle, cups with only +30 deg allowed: 0.10 and 0.25 poured; pans: 5 of 5 filled). Positive yaws
    # beyond 45 reached no pour on the episodes tried; a list such as [0, 30, -30, -60, 45, -90] turns the
    # others on.
    yaws: [0.0]
    tilt_time: 3.0
    tilt_settle: 0.5               # at full tilt before the hold
    untilt_time: 3.0
    untilt_settle: 0.2
  hold:
    flow_quiet_time: 1.0           # without any particle leaving the bottle ends the hold
    max_time: 4.0
    min_time: 1.0
  place:
    height: 0.006                  # of the bottle's base above the counter when released
    speed: 0.1
    settle: 0.3
    release_lift: 0.1              # the open hand straight up off the released bottle
    release_speed: 0.15
    retreat_distance: 0.05         # back (horizontally), then
    retreat_lift: 0.15             # up
  looks:
    # The closed loop looks at the bottle with the wrist camera from the approach's first pose: a bottle seen this
    # far (m) from where the plan put it is planned for again (a few mm are the two cameras' scatter).
    grasp_replan_distance: 0.01
    # The closed loop looks at the container again after the lift; it plans the pour again when the opening
    # moved this far (m): a few mm are the estimate's own scatter between two looks. An opening seen farther than
    # pour_gate from where it was is taken for another object (a misdetection) and ignored.
    pour_replan_distance: 0.01
    pour_gate: 0.15
    # An opening whose radius or rim height differs from the first look's by more than this (m) is not the
    # container either (an undisturbed learned episode: a confident "pan" 1 cm wide, 16 cm above the pan's rim, with
    # the arm over the counter); a container that slides keeps both.
    pour_size_gate: 0.015

# The pour task's success verdict (control/task.py), judged on the liquid when the run has ended.
verdict:
  success_poured_fraction: 0.8     # poured at least this: success
  spill_fraction_limit: 0.2        # spilled more than this: the failure is `spilled`

# The skills (control/skills.py): the control rate, speed bounds, tolerances and gripper timing.
skills:
  control_dt: 0.02                 # s between IK updates (50 Hz)
  max_speed: 0.25                  # m/s peak tool speed of a straight move
  max_angular_speed: 0.8           # rad/s
  min_motion_time: 0.3             # s: the shortest straight move, however short its distance
  max_joint_speed: 0.8             # rad/s: the fastest joint's peak speed in a joint-space move
  min_joint_move_time: 0.5         # s: the shortest joint-space move
  settle_time: 0.3                 # s held at the end of each motion unless the sequencer says otherwise
  ik_position_tolerance: 0.01      # m: an IK residual above this at a motion's end is ik_infeasible
  ik_rotation_tolerance: 0.05      # rad
  close_time: 0.8                  # s to close the gripper
  open_time: 0.5
  grasp_min_width_ratio: 0.6       # finger gap / expected width below this: nothing in the hand
  grasp_max_width_ratio: 1.15      # above this: the fingers are not on the bottle

# The differential IK (control/ik.py, mink): task weights, damping, collision avoidance.
ik:
  position_cost: 1.0
  orientation_cost: 0.5
  lm_damping: 1.0e-4
  posture_cost: 5.0e-3
  damping: 1.0e-3
  min_distance: 0.008              # m kept between the hand (and the carried bottle) and every obstacle
  detection_distance: 0.04         # m at which the collision limit starts to act
  collision_gain: 0.5
  # Kitchen geoms whose bounding sphere reaches into this box (world m, low and high corners) are obstacles.
  environment_box: [[-0.7, 0.15, 1.55], [0.7, 1.1, 2.5]]
  # Joint speeds the IK may ask: this share of what the position actuators sustain against the joints' damping
  # (force limit / damping), capped by the datasheet's.
  actuator_speed_headroom: 0.8
  # The static solve of the plans' IK checks and rehearsals: integration step (s), iteration limit and the
  # tolerances (m, rad) within which it has converged.
  solve_step: 0.02
  solve_max_iterations: 400
  solve_position_tolerance: 0.001
  solve_rotation_tolerance: 0.01

# Joint-space planning of the free-space motions (control/planning/: OMPL's RRT-Connect against the IK model's
# obstacles, the whole arm watched) and their time parameterisation (ruckig): distances m, angles rad.
planning:
  # true: the approach's joint move and its descent to the pregrasp, the back-off's and the return's motions are
  # planned and timed here; false: they are the minimum-jerk joint line and the straight tool lines.
  enabled: true
  clearance: 0.005                 # of the hand, the fingers, the wrist and a held bottle (the IK keeps 0.008)
  proximal_clearance: 0.02         # of the upper arm (links 2-3), which the IK does not watch
  joint_margin: 0.02               # kept from each joint limit
  check_step: 0.01                 # rad (Euclidean over the 7 joints) between two collision checks of a segment
  range: 0.3                       # RRT-Connect's longest extension
  # The planner's budget: collision checks (~0.3 ms each), the same on every machine; the wall-clock limit (s)
  # is a safety stop only.
  max_checks: 20000
  time_limit: 10.0
  seed: 0                          # OMPL's seed for an episode's first planning call; each later one adds 1
  # Goal configurations for a pose: the IK from the nominal seed, then from random seeds within the spread of it.
  goal_seeds: 4
  goal_seed_spread: 0.6
  goal_tolerance: 0.002            # m of IK residual a goal configuration may keep
  goal_max_iterations: 200         # of the IK's solve from each goal seed
  carry_max_tilt: 0.15             # rad from upright a planned motion may tilt a held bottle (the return's)
  # The trajectories' velocity limit per arm joint: this share of what the position actuators sustain against the
  # joints' damping (force limit / damping: 0.87 rad/s for joints 1-4, 1.2 for 5-7; the IK asks at most
  # ik.actuator_speed_headroom of it): the rest of the force limit is the accelerations' and the bias forces'.
  velocity_headroom: 0.95
  # Their acceleration and jerk limits per arm joint: half the Franka's datasheet accelerations (15, 7.5, 10, 12.5,
  # 15, 20, 20 rad/s^2) and a 40th of its jerks (7500, 3750, 5000, 6250, 7500, 10000, 10000 rad/s^3). The joint
  # servo feeds their inertia torque forward: along the approach's joint move from the start pose (oracle seed 0,
  # 3.1 s) the largest joint's error stays below 0.2 mrad (the minimum-jerk line without planning: 3.2 mrad).
  max_acceleration: [7.5, 3.75, 5.0, 6.25, 7.5, 10.0, 10.0]
  max_jerk: [187.5, 93.75, 125.0, 156.25, 187.5, 250.0, 250.0]
  # s held at the end of a planned trajectory: it ends at rest on its target (the servo within 0.2 mrad of it),
  # so nothing is left to settle.
  settle_time: 0.0
  # The approach's descent from its first pose to the pregrasp (8 cm down) runs as a timed joint segment when its
  # tool stays within this (m) of the straight line the differential IK would follow; else as that line. The
  # bottle itself is no obstacle of the planner's: at the pregrasp the finger pads stand pregrasp_distance (7 cm)
  # behind its axis, 2 cm or more from its body, and the segment bows 3-4 mm (oracle seed 0: 3.5 mm).
  line_tolerance: 0.005

# Liquid is "inside" a container (or the bottle) when its centre lies inside that object's inner volume: the
# polygon its collision wall encloses at the particle's height, between the floor and the rim.
metrics:
  bottle_upright_max_tilt: 0.35    # rad; above this the bottle is not upright
  unstable_velocity: 50.0          # m/s or rad/s on any dof means the simulation blew up
  # A particle outside the target and the bottle is in flight (not yet spilled) while it moves faster than this
  # and touches nothing but other particles. The contact test matters: the particles are frictionless, and one
  # that landed on a surface slides on for ever (0.026 m/s, 2.5 s after an episode's end).
  in_flight_speed: 0.05            # m/s; a particle falling from the mouth to the rim reaches ~1 m/s

# Every task object class: what all its families share (mass, friction, colours, which part carries which
# affordance), then its shape families. A family names a `shape` (sim/objects.py `primitive`, or the mesh
# shapes `bottle`, `vessel`, `tool` of sim/mesh_objects.py) and the ranges of that shape's parameters, and its
# `split`: `train` families appear in the training data, `novel` families never do (they measure how the detector
# and the geometry carry over to shapes they were not built on), `primitives` are the hand-built primitive shapes
# the project began with, kept to compare with their figures; `assets_train` and `assets_novel` are LIBERO's models
# (`shape: asset`, `asset: <group>/<name>`, a `scale` range; pip install -e '.[assets]'), the held-out ones of other
# meshes, and take the tools from the train families. `run_demo.py --objects SPLIT` picks a family set.
# A list of words (handle_section) is a choice, drawn uniformly.
objects:
  bottle:
    class: bottle
    mass: 0.15
    friction: [1.2, 0.01, 0.0001]
    color_hue: [0.25, 0.45]       # greens and teal glass
    color_saturation: [0.4, 0.8]
    color_value: [0.45, 0.8]
    band_probability: 0.6         # a paper label around the body
    affordances: {body: w-grasp, shoulder: w-grasp, neck: contain, bottom: w-grasp}
    families:
      primitive:
        split: primitives
        shape: primitive
        sides: 16
        radius: [0.029, 0.033]        # outer radius of the body (the gripper opens to 8 cm)
        body_height: [0.12, 0.14]
        shoulder_height: 0.03
        neck_height: 0.035
        opening_radius: 0.014         # inner radius of the neck
        wall_thickness: 0.004
      straight:
        split: train
        shape: bottle
        sides: 16                     # collision boxes around the wall
        body_radius: [0.028, 0.033]   # outer radius at the widest (the gripper opens to 8 cm)
        body_height: [0.11, 0.14]
        belly: 0.0                    # 0: a cylinder; > 0: the body's ends this much narrower than its widest
        shoulder_height: [0.02, 0.035]
        neck_radius: [0.013, 0.016]   # inner radius of the neck (the opening)
        neck_height: [0.025, 0.04]
        wall_thickness: 0.004
      wine:
        split: train
        shape: bottle
        sides: 16
        body_radius: [0.029, 0.033]
        body_height: [0.10, 0.12]
        belly: 0.0
        shoulder_height: [0.04, 0.055]
        neck_radius: [0.012, 0.014]
        neck_height: [0.045, 0.06]
        wall_thickness: 0.004
      jar:
        split: train
        shape: bottle
        sides: 16
        body_radius: [0.03, 0.033]
        body_height: [0.075, 0.095]
        belly: [0.0, 0.05]
        shoulder_height: [0.01, 0.018]
        neck_radius: [0.018, 0.022]
        neck_height: [0.012, 0.02]
        wall_thickness: 0.004
      flask:
        split: novel
        shape: bottle
        sides: 16
        body_radius: [0.03, 0.034]
        body_height: [0.09, 0.11]
        belly: [0.15, 0.25]
        shoulder_height: [0.03, 0.045]
        neck_radius: [0.012, 0.015]
        neck_height: [0.04, 0.055]
        wall_thickness: 0.004
      # LIBERO's one bottle mesh (sim/asset_objects.py): its cork left out, a hollow wall revolved inside its
      # measured outer profile, 3 mm thick. The white bottle is the same mesh with another label.
      libero_wine:
        split: assets_train
        shape: asset
        asset: turbosquid_objects/wine_bottle
        scale: [1.35, 1.45]           # 2.2 cm -> 3.0-3.2 cm body radius, 20-22 cm tall
        sides: 16
        wall_thickness: 0.003
      libero_white:
        split: assets_novel
        shape: asset
        asset: turbosquid_objects/white_bottle
        scale: [1.35, 1.45]
        sides: 16
        wall_thickness: 0.003

  bowl:
    class: bowl
    mass: 0.3
    friction: [0.8, 0.01, 0.0001]
    color_hue: [0.0, 1.0]
    color_saturation: [0.2, 0.7]
    color_value: [0.55, 0.95]
    band_probability: 0.3
    affordances: {inner: contain, outer: w-grasp, floor: contain}
    families:
      primitive:
        split: primitives
        shape: primitive
        sides: 20
        radius: [0.075, 0.09]         # inner radius at the rim
        floor_radius_ratio: 0.7
        height: [0.05, 0.065]
        wall_thickness: 0.005
      hemisphere:
        split: train
        shape: vessel
        wall: hemisphere
        sides: 20
        radius: [0.075, 0.09]
        floor_radius_ratio: [0.3, 0.4]
        height: [0.05, 0.065]
        wall_thickness: 0.005
      conical:
        split: train
        shape: vessel
        wall: straight
        sides: 20
        radius: [0.075, 0.09]
        floor_radius_ratio: [0.35, 0.5]
        height: [0.045, 0.06]
        wall_thickness: 0.005
      flared:
        split: novel
        shape: vessel
        wall: flared
        sides: 20
        radius: [0.075, 0.09]
        floor_radius_ratio: [0.55, 0.7]
        height: [0.045, 0.06]
        wall_thickness: 0.005
      # LIBERO's models, scaled to a kitchen bowl's size (their outer radius at the rim, height)
      libero_black:
        split: assets_train
        shape: asset
        asset: stable_scanned_objects/black_bowl
        scale: [1.35, 1.55]           # 5.6 cm -> 7.6-8.7 cm, 7.2-8.2 cm tall
      libero_white:
        split: assets_train
        shape: asset
        asset: stable_scanned_objects/white_bowl
        scale: [1.8, 2.1]             # 4.2 cm -> 7.6-8.8 cm, 6.3-7.4 cm tall
      libero_ramekin:
        split: assets_novel
        shape: asset
        asset: stable_scanned_objects/red_ramekin
        scale: [1.6, 1.8]             # 4.4 cm -> 7.0-7.9 cm, 6.9-7.7 cm tall

  cup:
    class: cup
    mass: 0.25
    friction: [0.8, 0.01, 0.0001]
    color_hue: [0.0, 1.0]
    color_saturation: [0.3, 0.8]
    color_value: [0.5, 0.95]
    band_probability: 0.3
    affordances: {inner: contain, outer: w-grasp, floor: contain, handle: grasp}
    families:
      primitive:
        split: primitives
        shape: primitive
        sides: 16
        radius: [0.042, 0.05]
        floor_radius_ratio: 0.9
        height: [0.085, 0.1]
        wall_thickness: 0.004
      straight:
        split: train
        shape: vessel
        wall: straight
        sides: 16
        radius: [0.04, 0.05]
        floor_radius_ratio: [0.9, 0.97]
        height: [0.08, 0.1]
        wall_thickness: 0.004
      mug:
        split: train
        shape: vessel
        wall: straight
        sides: 16
        radius: [0.04, 0.048]
        floor_radius_ratio: [0.92, 1.0]
        height: [0.08, 0.095]
        wall_thickness: 0.004
        handle: mug
        handle_radius: [0.005, 0.007]
        handle_reach: [0.025, 0.035]
      tapered:
        split: novel
        shape: vessel
        wall: straight
        sides: 16
        radius: [0.045, 0.052]
        floor_radius_ratio: [0.6, 0.72]
        height: [0.085, 0.1]
        wall_thickness: 0.004
      libero_red_mug:
        split: assets_train
        shape: asset
        asset: turbosquid_objects/red_coffee_mug
        scale: [0.9, 1.0]             # body 4.6 cm -> 4.1-4.6 cm, 12.2-13.5 cm tall
        mass: 0.3
      libero_porcelain:
        split: assets_train
        shape: asset
        asset: turbosquid_objects/porcelain_mug
        scale: [0.85, 0.95]           # body 5 cm -> 4.3-4.8 cm, 9.8-10.9 cm tall
        mass: 0.3
      libero_mug:
        split: assets_novel
        shape: asset
        asset: custom_objects/libero_mug
        scale: [0.95, 1.05]           # body 4.5 cm, 6.8-7.6 cm tall
        mass: 0.3

  pan:
    class: pan
    mass: 0.8
    friction: [0.8, 0.01, 0.0001]
    color_hue: [0.0, 0.12]
    color_saturation: [0.0, 0.25]
    color_value: [0.15, 0.4]
    handle_color_value: [0.05, 0.2]
    affordances: {inner: contain, outer: contain, floor: contain, handle: grasp}
    families:
      primitive:
        split: primitives
        shape: primitive
        sides: 24
        radius: [0.1, 0.115]
        floor_radius_ratio: 0.92
        height: [0.04, 0.05]
        wall_thickness: 0.005
        handle_length: [0.13, 0.16]
        handle_width: 0.025
        handle_thickness: 0.012
      straight:
        split: train
        shape: vessel
        wall: straight
        sides: 24
        radius: [0.1, 0.115]
        floor_radius_ratio: [0.92, 0.97]
        height: [0.04, 0.05]
        wall_thickness: 0.005
        handle: pan
        handle_length: [0.13, 0.16]
        handle_radius: [0.008, 0.011]
        handle_angle: [0.0, 0.15]     # rad above the horizontal
      flared:
        split: novel
        shape: vessel
        wall: straight
        sides: 24
        radius: [0.1, 0.115]
        floor_radius_ratio: [0.78, 0.86]
        height: [0.04, 0.05]
        wall_thickness: 0.005
        handle: pan
        handle_length: [0.12, 0.15]
        handle_radius: [0.009, 0.012]
        handle_angle: [0.15, 0.35]
      libero_frypan:
        split: assets_novel
        shape: asset
        asset: stable_scanned_objects/chefmate_8_frypan
        scale: [0.95, 1.05]           # an 8-inch pan: body 10 cm, its handle 16 cm beyond

  knife:
    class: knife
    mass: 0.08
    friction: [0.8, 0.01, 0.0001]
    color_value: [0.05, 0.5]
    affordances: {blade: cut, handle: grasp}
    families:
      primitive:
        split: primitives
        shape: primitive
        blade_length: [0.11, 0.14]
        blade_width: 0.022
        handle_length: [0.09, 0.11]
        handle_width: 0.02
        thickness: 0.012
      chef:
        split: train
        shape: tool
        head: blade
        head_length: [0.11, 0.15]
        head_width: [0.022, 0.035]
        head_thickness: 0.003
        tip_drop: [0.3, 0.6]          # the tip this fraction of the blade's width below the spine
        handle_section: [round, square]
        handle_length: [0.09, 0.12]
        handle_width: [0.018, 0.024]
        handle_thickness: [0.014, 0.02]
      santoku:
        split: train
        shape: tool
        head: blade
        head_length: [0.1, 0.13]
        head_width: [0.035, 0.045]
        head_thickness: 0.003
        tip_drop: [0.85, 1.0]         # a sheep's-foot tip: the spine curves down to the edge
        handle_section: [round, square]
        handle_length: [0.09, 0.12]
        handle_width: [0.018, 0.024]
        handle_thickness: [0.014, 0.02]
      bread:
        split: train
        shape: tool
        head: blade
        head_length: [0.15, 0.19]
        head_width: [0.02, 0.028]
        head_thickness: 0.003
        tip_drop: [0.0, 0.25]
        handle_section: [round, square]
        handle_length: [0.1, 0.13]
        handle_width: [0.018, 0.024]
        handle_thickness: [0.014, 0.02]
      nakiri:
        split: train
        shape: tool
        head: nakiri                  # a rectangular blade, its spine's front corner rounded
        head_length: [0.13, 0.17]
        head_width: [0.04, 0.05]
        head_thickness: 0.003
        handle_section: [round, square]
        handle_length: [0.1, 0.13]
        handle_width: [0.018, 0.024]
        handle_thickness: [0.014, 0.02]
      carving:
        split: train
        shape: tool
        head: blade
        head_length: [0.16, 0.2]      # a long narrow slicer
        head_width: [0.024, 0.032]
        head_thickness: 0.003
        tip_drop: [0.5, 0.8]
        handle_section: [round, square]
        handle_length: [0.1, 0.13]
        handle_width: [0.018, 0.024]
        handle_thickness: [0.014, 0.02]
      cleaver:
        split: novel
        shape: tool
        head: cleaver
        head_length: [0.1, 0.13]
        head_width: [0.045, 0.06]
        head_thickness: 0.004
        handle_section: [oval]
        handle_length: [0.09, 0.11]
        handle_width: [0.02, 0.026]
        handle_thickness: [0.016, 0.02]
      paring:
        split: novel
        shape: tool
        head: blade
        head_length: [0.06, 0.085]    # a small pointed blade on a short handle
        head_width: [0.015, 0.02]
        head_thickness: 0.002
        tip_drop: [0.4, 0.7]
        handle_section: [oval]
        handle_length: [0.075, 0.09]
        handle_width: [0.016, 0.02]
        handle_thickness: [0.013, 0.017]
      butter:
        split: novel
        shape: tool
        head: paddle                  # a narrow blade with a rounded end: a spatula's outline on a knife
        head_length: [0.08, 0.1]
        head_width: [0.018, 0.024]
        head_thickness: 0.002
        end_depth: [0.3, 0.5]
        handle_section: [oval]
        handle_length: [0.085, 0.1]
        handle_width: [0.016, 0.02]
        handle_thickness: [0.012, 0.016]

  spatula:
    class: spatula
    mass: 0.06
    friction: [0.8, 0.01, 0.0001]
    color_value: [0.1, 0.9]
    affordances: {head: support, handle: grasp}
    families:
      primitive:
        split: primitives
        shape: primitive
        head_length: [0.07, 0.09]
        head_width: [0.055, 0.07]
        handle_length: [0.15, 0.18]
        handle_width: 0.02
        thickness: 0.01
      turner:
        split: train
        shape: tool
        head: turner
        head_length: [0.07, 0.09]
        head_width: [0.055, 0.07]
        head_thickness: 0.004
        handle_section: [round, square]
        handle_length: [0.15, 0.18]
        handle_width: [0.018, 0.022]
        handle_thickness: [0.01, 0.016]
      paddle:
        split: train
        shape: tool
        head: paddle
        head_length: [0.07, 0.1]
        head_width: [0.045, 0.065]
        head_thickness: 0.004
        end_depth: [0.15, 0.35]       # the rounded end's depth, fraction of the head's length
        handle_section: [round, square]
        handle_length: [0.15, 0.18]
        handle_width: [0.018, 0.022]
        handle_thickness: [0.01, 0.016]
      server:
        split: train
        shape: tool
        head: blade                   # a pie server: a pointed, knife-like outline on a spatula
        head_length: [0.08, 0.1]
        head_width: [0.05, 0.065]
        head_thickness: 0.003
        tip_drop: [0.4, 0.6]
        handle_section: [round, square]
        handle_length: [0.14, 0.17]
        handle_width: [0.018, 0.022]
        handle_thickness: [0.01, 0.016]
      round:
        split: novel
        shape: tool
        head: oval
        head_length: [0.06, 0.08]
        head_width: [0.05, 0.065]
        head_thickness: 0.004
        handle_section: [oval]
        handle_length: [0.15, 0.18]
        handle_width: [0.018, 0.022]
        handle_thickness: [0.012, 0.016]
      fish:
        split: novel
        shape: tool
        head: slanted                 # a long thin head whose end is cut at a slant
        head_length: [0.09, 0.12]
        head_width: [0.06, 0.075]
        head_thickness: 0.003
        slant: [0.15, 0.3]            # one end corner this fraction of the head's length behind the other
        handle_section: [oval]
        handle_length: [0.14, 0.17]
        handle_width: [0.018, 0.022]
        handle_thickness: [0.012, 0.016]

  hammer:
    class: hammer
    mass: 0.35
    friction: [0.8, 0.01, 0.0001]
    color_value: [0.15, 0.6]
    affordances: {head: pound, handle: grasp}
    families:
      primitive:
        split: primitives
        shape: primitive
        head_length: [0.08, 0.1]
        head_width: 0.028
        handle_length: [0.2, 0.24]
        handle_width: 0.022
        thickness: 0.022
      block:
        split: train
        shape: tool
        head: block
        head_length: [0.08, 0.1]
        head_width: [0.025, 0.03]
        head_thickness: [0.022, 0.028]
        handle_section: [square, round]
        handle_length: [0.2, 0.24]
        handle_width: [0.02, 0.024]
        handle_thickness: [0.02, 0.024]
      sledge:
        split: train
        shape: tool
        head: block
        head_length: [0.075, 0.09]
        head_width: [0.03, 0.038]
        head_thickness: [0.03, 0.036]
        handle_section: [square, round]
        handle_length: [0.2, 0.24]
        handle_width: [0.02, 0.024]
        handle_thickness: [0.02, 0.024]
      mallet:
        split: novel
        shape: tool
        head: mallet
        head_length: [0.08, 0.1]
        head_width: [0.035, 0.045]
        head_thickness: [0.035, 0.045]  # the mallet's diameter
        handle_section: [oval]
        handle_length: [0.2, 0.24]
        handle_width: [0.02, 0.024]
        handle_thickness: [0.018, 0.022]

task:
  source: bottle
  targets: [bowl, cup, pan]        # each episode names one of these
  distractors: [knife, spatula, hammer]
  distractor_count: [0, 2]         # inclusive
  object_yaw: [-3.14159, 3.14159]
  # The bottle and the target stand side by side; these bound their centre distance.
  bottle_target_distance: [0.2, 0.4]

# The put-away task (`run_demo.py --task put_away`): a tool picked up by its handle and put into a container.
put_away:
  tools: [knife, spatula, hammer]  # each episode names one of these
  containers: [bowl, pan]          # and one of these (a tool lies across a cup's opening rather than in it)
  distractor_count: [0, 1]         # other tools besides, inclusive
  # The tools whose far end dips into the container at the release (motion.release_pitch): a compact heavy head,
  # dropped level, knocked a pan away; a spatula's broad head, dipped, slid out of a bowl. By class: the head's
  # extent seen through the learned masks (its junction with the handle blurred) did not tell a hammer's apart.
  dipping_tools: [hammer]
  # The handle grasp from the tool's `grasp` points (perception/handle_grasp.py), m.
  handle:
    edge_percentile: 1.0           # a handle's ends and sides: this percentile and 100 minus it
    slice_length: 0.01             # the handle's width is measured over this much of its length
    min_width: 0.006               # narrower: a stray row of pixels or the handle's thin end
    max_width: 0.05                # the open fingers (8 cm) close across this with room on both sides
    end_margin: 0.015              # the fingers stay this far from the handle's ends
    # The grasp this far along the handle from the working part's end (at most at the middle): the tool's centre
    # of mass lies beyond the handle, and gripped at its middle a knife turned out of the fingers in the carry.
    working_end_offset: 0.025
    outlier_mads: 5.0              # a handle's or a head's points this many robust sigmas from the median: stray
  # The motions (control/put_away.py): m, m/s, s.
  motion:
    approach_height: 0.08          # above the grasp before the straight descent onto the handle
    approach_high: 0.2             # the joint moves end this far above the grasp (the IK goes down from there)
    joint_path_samples: 24         # configurations checked for clearance along each joint move
    via_heights: [0.35, 0.5]       # a blocked joint move is tried through the hand this high above the grasp
    # The fingers' lowest pads (a capsule across each finger, 7 mm radius, its centre 42.9 mm below the tool site
    # along the approach) close on the handle with their centre this far above its mid-height: there a round
    # handle's sides face the pads; closed 4 mm below its top, the contact normals tilted 20-30 deg and the squeeze
    # pushed the handle down out of the fingers in the lift. Their tips stay above the counter by
    # fingertip_clearance.
    tip_pad_depth: 0.0429
    tip_pad_radius: 0.007
    tip_pad_above_middle: 0.0
    fingertip_clearance: 0.0015
    # Closed on an 18 mm spatula handle the finger gap reads 21.7-21.8 mm: the pads meet it above their tips.
    finger_gap_offset: 0.003
    min_held_gap: 0.005            # while carrying, a gap below this is a hand closed on nothing
    slip_debounce: 0.1             # s; a finger's contact with a light handle drops out for a tick or two
    grasp_min_distance: 0.0005     # the IK's margin to the counter on the last leg down (ik.min_distance elsewhere)
    descend_speed: 0.08
    grasp_settle: 0.3
    lift_clearance: 0.05           # of the held tool's lowest point above the tallest obstacle and the rim
    # The carried tool passes over an obstacle whose footprint comes this near (m) the tool's axis anywhere along
    # the planned transport (its half-width and a margin); carried over every obstacle on the counter, the
    # hand went out of the arm's reach above a tool 65-70 cm from the base.
    sweep_margin: 0.03
    sweep_samples: 20              # poses of the transport checked
    carry_speed: 0.15
    carry_angular_speed: 0.3       # rad/s; at the skills' 0.8 a knife's blade swung out of the fingers
    far_end_inset: 0.015           # the tool's far end at least this far inside the far wall at the release
    # and, as far as far_end_inset allows, the grasp this far inside the near rim (a spatula's centre of mass lies
    # 2-3 cm behind its grasp: with its head centred over a small bowl it tipped out over the near rim)
    grasp_inset: 0.035
    release_clearance: 0.015       # of the tool's lowest point above the rim at the release
    # At the release the held tool's far end dips into the container by up to release_pitch (rad) below the
    # horizontal, staying inside the cone from the rim to floor_clearance above the counter at the centre (a
    # bowl's wall curves in): dropped level from above a pan's rim, a hammer's head knocked the pan 3-10 cm away.
    release_pitch: 0.5236
    floor_clearance: 0.015
    release_settle: 1.0            # the open hand waits while the tool falls in
    # The tool's heading at the release from the base -> container direction (rad), tried in the order of the
    # turn the held tool needs to reach it, least first; a heading whose tool would lie across the container's
    # handle is skipped (the tool rests on it instead of falling in).
    place_yaws: [0.0, 0.5236, -0.5236, 1.0472, -1.0472, 1.5708, -1.5708]
    keep_clear_margin: 0.01
    retreat_lift: 0.12
    # The IK's seed for the first pose: the hand pointing down at (0, 0.5, 1.75) m, turned about joint 1 to the tool.
    ready_q: [0.0, 0.69, 0.0, -2.28, 0.0, 1.4, 0.0]
    # The joint move from the start passes the pour's ready posture (the tool horizontal,
    # sequencer.approach.ready_q, read from there): straight from the start to a hand pointing down, the wrist
    # swings through the hood.
  # The verdict (pour/put_away/verdict.py): m, m/s, rad.
  verdict:
    container_max_shift: 0.02
    container_max_tilt: 0.35
    rest_speed: 0.02
    over_rim_height: 0.05
    wall_tolerance: 0.005
  # The tool's contacts with torsional friction (condim 4, objects.<tool>.friction's second value): the fingers
  # hold a handle with a contact on each side, and with point friction alone (condim 3) nothing resists the
  # tool turning about the closing axis: gripped off its centre of mass, it pivoted out of the fingers in the lift.
  tool_condim: 4
  # The held tool's friction: physics.cone and physics.impratio for this task. Pyramidal cones at impratio 1 let
  # a held object creep down the fingers (physics: above); a 1-2 cm handle held by the fingertips slid out of
  # them in the lift. Elliptic cones at impratio 10 stop the creep; the pour keeps the physics it was tuned with.
  elliptic_cone: true
  impratio: 10.0
  # N per finger on the handle: the fingers' position gain is set from the handle's expected width so that they
  # squeeze this hard (robot.finger_grip_gain squeezes a 1-2 cm handle with 5-10 N, a bottle with 33 N).
  grip_force: 30.0
  # MuJoCo's soft contacts let a held handle creep down the finger pads (on a round handle gripped above its
  # middle, as a thin one on the counter must be, the squeeze pushes it down): the no-slip solver's passes on the
  # friction forces stop the creep, for the put-away only.
  noslip_iterations: 5
  # The second look (once the tool is lifted) re-plans the place when the container's opening moved more than
  # this (m); nearer, the first look's targets stand (the hand and the held tool now hide part of the container).
  relook_min_shift: 0.015
  rest_wait: 3.0                   # s of physics after the retreat for the tool to come to rest
  episode_time_limit: 40.0         # of simulated time
