# Marker map of the bundled synthetic sample (bags/synthetic_walk*, bags/synthetic_static.tsv),
# written by `legfoot synth` (legfoot_ros/synth.py): labels <side>_M<i> are the 13 protocol
# markers of thesis table 5.1 themselves, fixed in the model's bodies. M10 and M11 exist only in
# the static trial: in a walking trial they are carried by the rear-foot markers (M5, M6, M9).
name: legfoot_synthetic
description: legfoot synth synthetic walk (model forward kinematics; m in the bag, mm in the TSV; Z up)
sides:
  right:
    M1: R_M1
    M2: R_M2
    M3: R_M3
    M4: R_M4
    M5: R_M5
    M6: R_M6
    M7: R_M7
    M8: R_M8
    M9: R_M9
    M10: {static_cluster: [R_M5, R_M6, R_M9], static_label: R_M10}
    M11: {static_cluster: [R_M5, R_M6, R_M9], static_label: R_M11}
    M12: R_M12
    M13: R_M13
  left:
    M1: L_M1
    M2: L_M2
    M3: L_M3
    M4: L_M4
    M5: L_M5
    M6: L_M6
    M7: L_M7
    M8: L_M8
    M9: L_M9
    M10: {static_cluster: [L_M5, L_M6, L_M9], static_label: L_M10}
    M11: {static_cluster: [L_M5, L_M6, L_M9], static_label: L_M11}
    M12: L_M12
    M13: L_M13
