name: long_route_mixed
description: >
  A long route through mixed traffic (Leaderboard route driving): from Town10HD road 1 in the south
  to road 10 in the north-east: 540 m through five junctions (three with traffic lights) and one
  lane change, with 30 vehicles and 40 pedestrians around the route.
town: Town10HD
seeds: [1, 2, 3]
start: {x: 24.33, y: -140.99, yaw: -0.0056}
goal: {x: 97.54, y: 34.61}
speed_cap: 11.0
timeout: 240.0
traffic: {vehicles: 30, pedestrians: 40, radius: 50, crossing_probability: 0.3}
