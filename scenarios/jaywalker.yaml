name: jaywalker
description: >
  A jaywalker (Leaderboard pedestrian crossing away from a crosswalk): on Town02 road 12, which has
  no crosswalks, a pedestrian steps off the right kerb 80 m ahead and crosses the whole road at
  1.4 m/s when the ego is 28 m away.
town: Town02
seeds: [1, 2, 3]
start: {x: 12.81, y: -109.52, yaw: 0.0036}
goal: {x: 174.81, y: -109.42}
speed_cap: 9.0
timeout: 45.0
traffic: {vehicles: 3, pedestrians: 8, radius: 120}
actors:
  - {id: jaywalker, type: pedestrian, behaviour: cross, at: {x: 84.80, y: -113.71}, speed: 1.4, trigger: {ego_within: 28}}
