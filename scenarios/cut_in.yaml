name: cut_in
description: >
  A vehicle cuts in (Leaderboard "vehicle cutting in"): on Town04's four-lane highway loop the car
  in the lane to the ego's left, 25 m ahead at 13 m/s, changes into the ego's lane in 2.5 s when the
  ego has closed to 18 m.
town: Town04
seeds: [1, 2, 3]
start: {x: -507.14, y: -260.90, yaw: -1.4624, speed: 14.0}
goal: {x: -99.55, y: -403.68}
speed_cap: 15.0
timeout: 90.0
traffic: {vehicles: 8, pedestrians: 0, radius: 200, speed_cap: 15.0}
actors:
  - {id: cutter, type: vehicle, behaviour: cut_in, at: {x: -499.20, y: -285.48, yaw: -1.3252}, speed: 13.0,
     side: right, duration: 2.5, trigger: {ego_within: 18}}
