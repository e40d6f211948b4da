# Parallel gripper with an 85 mm stroke, Robotiq-2F-85-like, modelled as boxes (sources: README.md here).
name: stroke85
hand_i: [0.0, 0.0, 1.0]
hand_k: [1.0, 0.0, 0.0]        # this gripper closes along the flange x axis
grasp_point: [0.0, 0.0, 0.1493]
min_opening: 0.0
max_opening: 0.085
min_contact_area: 0.00015
boxes:
  - name: coupling
    half_extents: [0.0375, 0.0375, 0.007]
    T_flange_box: {xyz: [0.0, 0.0, 0.007], rpy_deg: [0, 0, 0]}
  - name: palm
    half_extents: [0.0745, 0.0335, 0.0455]
    T_flange_box: {xyz: [0.0, 0.0, 0.0595], rpy_deg: [0, 0, 0]}
  - name: finger+
    half_extents: [0.008, 0.011, 0.0222]
    T_flange_box: {xyz: [0.008, 0.0, 0.1413], rpy_deg: [0, 0, 0]}
  - name: finger-
    half_extents: [0.008, 0.011, 0.0222]
    T_flange_box: {xyz: [-0.008, 0.0, 0.1413], rpy_deg: [0, 0, 0]}
