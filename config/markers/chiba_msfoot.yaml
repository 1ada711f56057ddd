# Marker map: Basel ChiBa Plug-in-Gait + multi-segment foot (../shared/data/chiba_msfoot).
# All eleven dynamic landmarks of the protocol exist on both legs. Substitutions (SOURCE.txt):
# M2 -> TOE (dorsum of the 2nd metatarsal just proximal to the toe crease, not on the phalanx),
# M6 -> PMT5 (base of the 5th metatarsal, the nearest marker to the cuboid),
# M12 -> TUB (tibial tuberosity). No static-only markers (M10, M11): theoretical talus link.
name: chiba_msfoot
description: ChiBa18_Norm Plug-in-Gait with extended foot markers (Vicon, mm, Z up)
sides:
  right:
    M1: RHLX
    M2: RTOE
    M3: RDMT1
    M4: RDMT5
    M5: RNAV
    M6: RPMT5
    M7: RANKM
    M8: RANK
    M9: RHEE
    M12: RTUB
    M13: RFIB
  left:
    M1: LHLX
    M2: LTOE
    M3: LDMT1
    M4: LDMT5
    M5: LNAV
    M6: LPMT5
    M7: LANKM
    M8: LANK
    M9: LHEE
    M12: LTUB
    M13: LFIB
# The files' EVENT group (context Right, one stance on a plate), written by
# fmoissenet/GaitEventsAlgorithms NormSubjects/MAIN_SOFAMEA2020.m: mFS/mFO are measured on
# the force plates (first/last sample above a 10 N threshold, written 2 and 3 frames late:
# frame index + first frame over the rate), eFS/eFO the same events estimated from the
# RDMT5/RHEE markers by Ghoussayni's velocity threshold, 3-4 (FS) and 6 (FO) frames before
# them. The measured ones are the events; the estimates are left out (a note says so).
# One stance only: no stride, so --events auto detects this foot's events (--events file:
# the stance, no gait-cycle axis).
events:
  IC: [mFS]
  TO: [mFO]
  ignore: [eFS, eFO]
