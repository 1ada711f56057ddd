# Marker map: OpenSim example subject01 (../shared/data/opensim_gait2354), a simple foot set.
# Fallback quality: M1/M2 both from the toe-tip marker (M2 constructed), M3/M4 from the medial
# and lateral toe markers at the metatarsal heads, M5 mirrored from the lateral midfoot marker
# about the superior one, M6 the lateral midfoot marker, M9 the heel. The malleoli and the knee
# markers exist only in the static trial: they are carried into the walking trial by the shank
# cluster (a marker fixed in the segment's frame during the static trial); M12/M13 use the
# femoral epicondyle markers, the nearest the set has to the tibial and fibular heads.
name: opensim_gait2354
description: OpenSim gait2354 example subject01 (TRC, mm, Y up; needs subject01_static.trc)
sides:
  right:
    M1: R.Toe.Tip
    M2: {combination: {R.Toe.Tip: 1.0}}
    M3: R.Toe.Med
    M4: R.Toe.Lat
    M5: {combination: {R.Midfoot.Sup: 2.0, R.Midfoot.Lat: -1.0}}
    M6: R.Midfoot.Lat
    M9: R.Heel
    M7: {static_cluster: [R.Shank.Upper, R.Shank.Front, R.Shank.Rear], static_label: R.Ankle.Med}
    M8: {static_cluster: [R.Shank.Upper, R.Shank.Front, R.Shank.Rear], static_label: R.Ankle.Lat}
    M12: {static_cluster: [R.Shank.Upper, R.Shank.Front, R.Shank.Rear], static_label: R.Knee.Med}
    M13: {static_cluster: [R.Shank.Upper, R.Shank.Front, R.Shank.Rear], static_label: R.Knee.Lat}
  left:
    M1: L.Toe.Tip
    M2: {combination: {L.Toe.Tip: 1.0}}
    M3: L.Toe.Med
    M4: L.Toe.Lat
    M5: {combination: {L.Midfoot.Sup: 2.0, L.Midfoot.Lat: -1.0}}
    M6: L.Midfoot.Lat
    M9: L.Heel
    M7: {static_cluster: [L.Shank.Upper, L.Shank.Front, L.Shank.Rear], static_label: L.Ankle.Med}
    M8: {static_cluster: [L.Shank.Upper, L.Shank.Front, L.Shank.Rear], static_label: L.Ankle.Lat}
    M12: {static_cluster: [L.Shank.Upper, L.Shank.Front, L.Shank.Rear], static_label: L.Knee.Med}
    M13: {static_cluster: [L.Shank.Upper, L.Shank.Front, L.Shank.Rear], static_label: L.Knee.Lat}
