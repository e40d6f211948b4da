# Parallel-jaw gripper, Franka-Hand-like (80 mm opening). Sources of every number: robots/grippers/README.md.
# Flange frame: z out of the flange (ROS-Industrial tool0). Boxes are drawn with the jaw closed.
name: parallel_jaw
hand_i: [0.0, 0.0, 1.0]        # along the fingers, out of the hand
hand_k: [0.0, 1.0, 0.0]        # closing axis, finger- -> finger+
grasp_point: [0.0, 0.0, 0.1034]   # m, the TCP between the pads near the finger tips
min_opening: 0.0
max_opening: 0.08
min_contact_area: 0.0001       # m^2 (1 cm^2) of pad on the contact face
boxes:
  - name: palm
    half_extents: [0.0315, 0.1025, 0.0292]
    T_flange_box: {xyz: [0.0, 0.0, 0.0292], rpy_deg: [0, 0, 0]}
  - name: finger+
    half_extents: [0.0105, 0.0065, 0.0275]
    T_flange_box: {xyz: [0.0, 0.0065, 0.0859], rpy_deg: [0, 0, 0]}
  - name: finger-
    half_extents: [0.0105, 0.0065, 0.0275]
    T_flange_box: {xyz: [0.0, -0.0065, 0.0859], rpy_deg: [0, 0, 0]}
