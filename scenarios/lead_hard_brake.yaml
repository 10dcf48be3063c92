name: lead_hard_brake
description: >
  Following a lead vehicle that brakes hard (Leaderboard scenario 2 "following leading vehicle";
  paper Fig. 5 following): on Town01's 300 m road 8 the lead, 28 m ahead at 10 m/s, brakes at
  7 m/s^2 to a stop at t = 8 s, waits 3 s and drives on.
town: Town01
seeds: [1, 2, 3]
start: {x: 392.37, y: -19.85, yaw: -1.5720, speed: 8.0}
goal: {x: 392.34, y: -304.85}
speed_cap: 11.0
timeout: 60.0
traffic: {vehicles: 4, pedestrians: 6, radius: 100}
actors:
  - {id: lead, type: vehicle, behaviour: hard_brake, route_s: 28, speed: 10.0, initial_speed: 9.0, route: ego,
     trigger: {time: 8.0}, decel: 7.0, hold: 3.0}
