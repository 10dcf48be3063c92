name: unprotected_left_turn
description: >
  Unprotected left turn with oncoming traffic (Leaderboard scenario 8): the ego comes from the east
  on Town01 road 0 and turns left into road 16 on a green it shares with four oncoming cars going
  straight on; it has to wait for a gap.
town: Town01
seeds: [1, 2, 3]
start: {x: 392.60, y: -0.63, yaw: 2.4264}
goal: {x: 334.88, y: -25.79}
speed_cap: 9.0
timeout: 60.0
traffic: {vehicles: 4, pedestrians: 8, radius: 100}
lights:
  - {at: {x: 348.23, y: 2.00}, start: green, elapsed: 0.0, green: 30.0}
actors:
  - {id: oncoming_0, type: vehicle, behaviour: drive, at: {x: 305.63, y: -1.98, yaw: -0.0005}, speed: 9.0,
     route: {x: 378.23, y: -2.02}}
  - {id: oncoming_1, type: vehicle, behaviour: drive, at: {x: 277.63, y: -1.97, yaw: -0.0001}, speed: 9.0,
     route: {x: 378.23, y: -2.02}}
  - {id: oncoming_2, type: vehicle, behaviour: drive, at: {x: 245.63, y: -1.97, yaw: -0.0001}, speed: 9.0,
     route: {x: 378.23, y: -2.02}}
  - {id: oncoming_3, type: vehicle, behaviour: drive, at: {x: 210.63, y: -1.96, yaw: -0.0001}, speed: 9.0,
     route: {x: 378.23, y: -2.02}}
