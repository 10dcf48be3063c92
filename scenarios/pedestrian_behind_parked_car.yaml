name: pedestrian_behind_parked_car
description: >
  The blind-spot case: a child hidden in front of a van parked on the kerb-side shoulder of Town10HD
  road 1 runs across the road when the ego is 20 m away (Leaderboard "pedestrian emerging from
  behind a parked vehicle"; paper Fig. 5 blind spot). Before that, a parked car opens its door
  into the ego's lane.
town: Town10HD
seeds: [1, 2, 3]
start: {x: 24.33, y: -140.99, yaw: -0.0056}
goal: {x: 109.06, y: -96.13}
speed_cap: 9.0
timeout: 45.0
traffic: {vehicles: 4, pedestrians: 10, radius: 80}
actors:
  - {id: car_door, type: vehicle, behaviour: parked, route_s: 30, offset: -2.75, door: true,
     trigger: {ego_within: 18}}
  - {id: van, type: vehicle, behaviour: parked, route_s: 62, offset: -2.8, length: 5.4, width: 2.0}
  - {id: child, type: pedestrian, behaviour: cross, hidden_behind: van, speed: 1.8, trigger: {ego_within: 20}}
