name: right_turn_nearby_vehicle
description: >
  Right turn at a signalised T-junction with a vehicle nearby (Leaderboard "signalised junction
  right turn"). The ego turns right from Town01 road 1 into road 16 while an oncoming car turns
  left into the same exit lane (it must yield: a left turn ranks below a right turn), and a
  second car follows the ego closely.
town: Town01
seeds: [1, 2, 3]
start: {x: 255.63, y: -1.97, yaw: -0.0001}
goal: {x: 334.88, y: -25.79}
speed_cap: 9.0
timeout: 60.0
traffic: {vehicles: 4, pedestrians: 8, radius: 100}
lights:
  - {at: {x: 325.63, y: -1.99}, start: green, elapsed: 0.0, green: 25.0}
actors:
  - id: oncoming_left
    type: vehicle
    behaviour: drive
    at: {x: 388.20, y: 1.66, yaw: 2.8961}
    route: {x: 334.88, y: -30.79}
    speed: 7.0
    wait: true
    trigger: {ego_within: 45, point: {x: 325.63, y: -1.99}}
  - {id: follower, type: vehicle, behaviour: drive, at: {x: 241.63, y: -1.96, yaw: -0.0001}, route: ego, speed: 9.0,
     initial_speed: 0.0}
