name: junction_pedestrians
description: >
  Right turn through Town10HD's big signalised junction with many pedestrians on its sidewalks and
  crosswalks (Leaderboard pedestrian-crossing scenarios; paper Fig. 5 pedestrians). Sixty walkers
  around the junction cross with probability 0.9; three more step onto the crosswalk of the ego's
  exit road as it approaches.
town: Town10HD
seeds: [1, 2, 3]
start: {x: 11.32, y: -13.22, yaw: 3.1388}
goal: {x: -41.85, y: 13.70}
speed_cap: 8.0
timeout: 60.0
traffic:
  vehicles: 10
  pedestrians: 60
  radius: 45
  around: {x: -48.5, y: -19.5}
  crossing_probability: 0.9
lights:
  - {at: {x: -28.68, y: -13.10}, start: green, elapsed: 0.0, green: 25.0}
actors:
  - {id: walker_north, type: pedestrian, behaviour: cross, at: {x: -37.1, y: -3.0}, to: {x: -57.7, y: -2.9},
     speed: 1.2, trigger: {ego_within: 30, point: {x: -47.4, y: -3.0}}}
  - {id: walker_south, type: pedestrian, behaviour: cross, at: {x: -57.7, y: -2.9}, to: {x: -37.1, y: -3.0},
     speed: 1.0, trigger: {ego_within: 22, point: {x: -47.4, y: -3.0}}}
  - {id: late_walker, type: pedestrian, behaviour: cross, at: {x: -37.1, y: -3.0}, to: {x: -57.7, y: -2.9},
     speed: 1.5, trigger: {ego_within: 12, point: {x: -47.4, y: -3.0}}}
