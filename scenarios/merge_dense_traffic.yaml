name: merge_dense_traffic
description: >
  Merging into dense traffic (Leaderboard lane-change scenarios; paper Fig. 5 merging): on Town06's
  five-lane road 40 the ego's route changes from lane -5 to lane -4, where a platoon of seven cars
  drives at 11 m/s with about 10 m gaps; the ego has to fit into a gap.
town: Town06
seeds: [1, 2, 3]
start: {x: 168.52, y: -244.58, yaw: -0.0003, speed: 10.0}
goal: {x: 548.52, y: -241.21}
speed_cap: 13.0
timeout: 60.0
traffic: {vehicles: 10, pedestrians: 0, radius: 200, speed_cap: 13.0}
actors:
  - {id: platoon_0, type: vehicle, behaviour: drive, at: {x: 138.52, y: -241.07, yaw: -0.0003}, speed: 11.0}
  - {id: platoon_1, type: vehicle, behaviour: drive, at: {x: 153.52, y: -241.08, yaw: -0.0003}, speed: 11.0}
  - {id: platoon_2, type: vehicle, behaviour: drive, at: {x: 168.52, y: -241.08, yaw: -0.0003}, speed: 11.0}
  - {id: platoon_3, type: vehicle, behaviour: drive, at: {x: 183.52, y: -241.09, yaw: -0.0003}, speed: 11.0}
  - {id: platoon_4, type: vehicle, behaviour: drive, at: {x: 198.52, y: -241.09, yaw: -0.0003}, speed: 11.0}
  - {id: platoon_5, type: vehicle, behaviour: drive, at: {x: 213.52, y: -241.10, yaw: -0.0003}, speed: 11.0}
  - {id: platoon_6, type: vehicle, behaviour: drive, at: {x: 228.52, y: -241.10, yaw: -0.0003}, speed: 11.0}
