name: red_light_runner
description: >
  A vehicle runs a red light (Leaderboard scenario 7): the ego crosses Town01's T-junction at x=338
  straight on its green while a car from road 16, facing red, sets off at 9 m/s when the ego is 40 m
  from the line and turns left across the ego's path without looking.
town: Town01
seeds: [1, 2, 3]
start: {x: 255.63, y: -1.97, yaw: -0.0001}
goal: {x: 368.23, y: -2.01}
speed_cap: 10.0
timeout: 45.0
traffic: {vehicles: 4, pedestrians: 6, radius: 100}
lights:
  - {at: {x: 325.63, y: -1.99}, start: green, elapsed: 0.0, green: 40.0}
actors:
  - id: runner
    type: vehicle
    behaviour: red_light_runner
    at: {x: 338.88, y: -40.79, yaw: 1.5702}
    route: {x: 305.63, y: 2.02}
    speed: 9.0
    initial_speed: 9.0
    trigger: {ego_within: 40, point: {x: 325.63, y: -1.99}}
