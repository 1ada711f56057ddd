# Marker map: Rehazenter ISB-style lower limb (../shared/data/rehazenter_2014001, Qualisys).
# Eight of the eleven dynamic landmarks. No hallux or toe marker (M1, M2): the toes have no frame
# and the MTP angle is not measured (held at zero, reported as assumed). No navicular or cuboid
# (M5, M6): constructed on the heel-to-metatarsal-head lines (the navicular tuberosity at about
# 58 % of the way from the calcaneus to the 1st metatarsal head, the cuboid at about 55 % of the
# way to the 5th), so the rear-foot and mid/fore-foot frames exist but are approximate.
name: rehazenter_2014001
description: Rehazenter adult walking dataset, ISB-style markers (Qualisys, mm, Z up)
sides:
  right:
    M3: R_FM1
    M4: R_FM5
    M5: {combination: {R_FCC: 0.42, R_FM1: 0.58}}
    M6: {combination: {R_FCC: 0.45, R_FM5: 0.55}}
    M7: R_TAM
    M8: R_FAL
    M9: R_FCC
    M12: R_TTC
    M13: R_FAX
  left:
    M3: L_FM1
    M4: L_FM5
    M5: {combination: {L_FCC: 0.42, L_FM1: 0.58}}
    M6: {combination: {L_FCC: 0.45, L_FM5: 0.55}}
    M7: L_TAM
    M8: L_FAL
    M9: L_FCC
    M12: L_TTC
    M13: L_FAX
