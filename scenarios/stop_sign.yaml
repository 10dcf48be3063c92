name: stop_sign
description: >
  An all-way stop (Leaderboard stop-sign scenarios): the ego crosses Town07's four-way stop at
  (-150, 35) northwards; it must come to a full stop at the line and then take its turn with the
  cross traffic, two cars arriving from the east and the west that stop there too.
town: Town07
seeds: [1, 2, 3]
start: {x: -149.33, y: -13.48, yaw: 1.5588}
goal: {x: -148.35, y: 68.31}
speed_cap: 9.0
timeout: 60.0
traffic: {vehicles: 6, pedestrians: 6, radius: 100}
actors:
  - {id: from_east, type: vehicle, behaviour: drive, at: {x: -116.44, y: 36.29, yaw: 3.1338}, speed: 8.0,
     route: {x: -183.83, y: 36.82}}
  - {id: from_west, type: vehicle, behaviour: drive, at: {x: -186.85, y: 33.74, yaw: -0.0077}, speed: 8.0,
     route: {x: -116.47, y: 33.19}}
