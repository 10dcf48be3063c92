name: oncoming_left_turn
description: >
  Left turn across path from the opposite direction (Leaderboard scenario 8 seen from the other car):
  the ego crosses Town01's T-junction at x=338 straight on its green while an oncoming car, held at
  x=385 until the ego is 45 m from the line, sets off at 9 m/s and turns left into road 16 across the
  ego's lane without yielding. Its heading points along its own lane until it is in the turn, so a
  constant-velocity prediction sees the conflict late; the map-based prediction has the turn as a
  hypothesis from the start.
town: Town01
seeds: [1, 2, 3]
start: {x: 255.63, y: -1.97, yaw: -0.0001}
goal: {x: 368.23, y: -2.01}
speed_cap: 10.0
timeout: 45.0
traffic: {vehicles: 0, pedestrians: 0, radius: 100}
lights:
  - {at: {x: 325.63, y: -1.99}, start: green, elapsed: 0.0, green: 40.0}
actors:
  - id: turner
    type: vehicle
    behaviour: red_light_runner
    at: {x: 385.0, y: 2.0, yaw: 3.1416}
    route: {x: 334.88, y: -25.79}
    speed: 9.0
    initial_speed: 9.0
    trigger: {ego_within: 45, point: {x: 325.63, y: -1.99}}
