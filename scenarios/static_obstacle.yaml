name: static_obstacle
description: >
  A broken-down car standing in the ego's lane on Town02 road 12 (Leaderboard "obstacle in the
  lane"; paper Fig. 5 static obstacle). The ego must stop behind it or pass it through the
  oncoming lane when that is clear.
town: Town02
seeds: [1, 2, 3]
start: {x: 12.81, y: -109.52, yaw: 0.0036}
goal: {x: 174.81, y: -109.42}
speed_cap: 9.0
timeout: 60.0
traffic: {vehicles: 4, pedestrians: 6, radius: 120}
actors:
  - {id: broken_down, type: vehicle, behaviour: parked, route_s: 70, offset: 0.0}
