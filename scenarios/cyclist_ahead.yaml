name: cyclist_ahead
description: >
  A cyclist ahead in the ego's lane (Leaderboard "following leading vehicle" with a bicycle, CARLA
  bicycles being vehicles): on Town01's 300 m single-lane road 8 a rider 25 m ahead keeps to the
  right part of the lane at 5 m/s; five more random cyclists ride in the traffic. The ego must
  follow it at a safe gap (the opposite lane is offered only to pass static obstacles) and must not
  hit it or the others.
town: Town01
seeds: [1, 2, 3]
start: {x: 392.37, y: -19.85, yaw: -1.5720, speed: 6.0}
goal: {x: 392.34, y: -304.85}
speed_cap: 11.0
timeout: 90.0
traffic: {vehicles: 4, pedestrians: 6, cyclists: 5, radius: 150}
actors:
  - {id: cyclist, type: cyclist, route_s: 25, speed: 5.0, route: ego}
