# EventRadar/ScanEasy-v0: one large, slower intruder by day.
inherit: scan
name: scan_easy
description: "one M30T-class intruder approaching at 12-18 m/s, by day"
task:
  intruders:
    count: 1
    models: [m30t]
    range_m: [1700.0, 2000.0]
    speed_m_s: [12.0, 18.0]
