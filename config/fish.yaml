# Both nodes of fish_sim on the paper's Fig. 6 case: A = pi/9, f = 1 Hz, k = 0.1 N*m/rad and the
# Table 1 geometry. Every parameter each node declares is listed (use_sim_time is left to the
# launch or command line). Doubles are written with a decimal point: ROS parameters are typed, and
# `1` would be an integer that a double parameter rejects.
# The keys are wildcards (`/**/sim_node`): they match the node in any namespace, so the file
# applies unchanged with `-r __ns:=/fish2` or the launch file's namespace argument (a plain
# `/sim_node:` key matches only the root namespace and is silently ignored elsewhere).
#   controller_node --ros-args --params-file config/fish.yaml
#   sim_node --ros-args -r __ns:=/fish2 --params-file config/fish.yaml
/**/controller_node:
  ros__parameters:
    amplitude: 0.3490658503988659  # A [rad] = pi/9, eq. (1)
    frequency: 1.0  # f [Hz], eq. (1)
    neutral_angle: 0.0  # theta0 [rad], eq. (1)
    rate: 200.0  # command rate [Hz]
    joint_name: peduncle_joint
/**/sim_node:
  ros__parameters:
    peduncle_length: 0.1  # l [m]
    fin_length: 0.06  # b [m]
    fin_height: 0.05  # h [m]
    fin_mass: 0.02  # m [kg]
    water_density: 1000.0  # rho [kg/m^3]
    drag_coefficient: 1.6  # C_D [-]
    joint_stiffness: 0.1  # k [N*m/rad] (Figs. 6-8; Table 1 prints the unit inverted)
    frame_id: peduncle_mount  # of fin/wrench: origin at the peduncle joint, axes of base_link
    peduncle_joint: peduncle_joint
    fin_joint: caudal_fin_joint
    command_timeout: 0.5  # [s]
    joint_model: quasi_static  # the paper's eq. (8); dynamic: msg_docs/dynamics.md
    added_mass_coefficient: 1.0  # C_a [-] (dynamic model)
    joint_damping_ratio: 0.05  # zeta [-] (dynamic model)
    body_model: tethered  # held still (the paper); free: swims (msg_docs/swimming.md)
    body_length: 0.25  # L [m] (body_model free)
    body_diameter: 0.08  # D [m]
    body_mass: 0.84  # M [kg], the whole fish
    body_drag_coefficient_surge: 0.3  # C_x [-]
    body_drag_coefficient_sway: 1.0  # C_y [-]
    odom_frame_id: odom
    base_frame_id: base_link
