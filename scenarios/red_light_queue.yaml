name: red_light_queue
description: >
  Stop behind a vehicle waiting at a red light (Leaderboard "stop behind a queue"; paper Fig. 5
  following/stopping). The ego drives east on Town01 road 1 towards the T-junction at x=338; a lead
  car 28 m ahead reaches the line first and waits for the red (13 s), then both go straight on.
town: Town01
seeds: [1, 2, 3]
start: {x: 255.63, y: -1.97, yaw: -0.0001}
goal: {x: 368.23, y: -2.01}
speed_cap: 10.0
timeout: 60.0
traffic: {vehicles: 6, pedestrians: 10, radius: 100}
lights:
  - {at: {x: 325.63, y: -1.99}, start: red, elapsed: 0.0}   # the ego's approach: red for the first 13 s
actors:
  - {id: lead, type: vehicle, behaviour: drive, route_s: 28, speed: 8.0, initial_speed: 6.0, route: ego}
