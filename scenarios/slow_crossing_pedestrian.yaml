name: slow_crossing_pedestrian
description: >
  A slow pedestrian (0.4 m/s) crossing on the crosswalk at the north edge of a Town04 junction: she
  steps off the west kerb at the start and is in the ego's lane from about 5 s to 10 s, while the
  ego approaches on a green light (Leaderboard pedestrian crossing; paper Fig. 5 stopping for a
  pedestrian); a second one starts from the east kerb when the ego is 20 m away.
town: Town04
seeds: [1, 2, 3]
start: {x: 310.89, y: 158.63, yaw: -1.5797}
goal: {x: 310.58, y: 80.67}
speed_cap: 9.0
timeout: 90.0
traffic: {vehicles: 4, pedestrians: 10, radius: 80}
lights:
  - {at: {x: 310.64, y: 130.63}, start: green, elapsed: 0.0, green: 60.0}
actors:
  - {id: slow_walker, type: pedestrian, behaviour: cross, at: {x: 307.6, y: 126.8}, to: {x: 318.5, y: 126.2},
     speed: 0.4}
  - {id: second_walker, type: pedestrian, behaviour: cross, at: {x: 318.5, y: 126.2}, to: {x: 307.0, y: 126.8},
     speed: 0.7, trigger: {ego_within: 20, point: {x: 312.7, y: 126.5}}}
