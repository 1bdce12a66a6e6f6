# EventRadar/ScanHard-v0: more and faster intruders at night, with distractors.
inherit: scan
name: scan_hard
description: "four intruders at 20-30 m/s at night, with birds, a kite and insects"
task:
  intruders:
    count: 4
    speed_m_s: [20.0, 30.0]
backend:
  scenario: scan_site_hard
