name: gnss_tunnel
description: >
  A tunnel for the localization filter: Town01's 300 m road 8 with light traffic, and no GNSS fix
  for 5 s (t = 8..13 s, at about 11 m/s) while the ego drives on IMU and speedometer alone.
town: Town01
seeds: [1, 2, 3]
start: {x: 392.37, y: -19.85, yaw: -1.5720}
goal: {x: 392.34, y: -304.85}
speed_cap: 11.0
timeout: 60.0
traffic: {vehicles: 4, pedestrians: 6, radius: 100}
navigation:
  gnss: {dropouts: [[8.0, 13.0]]}
