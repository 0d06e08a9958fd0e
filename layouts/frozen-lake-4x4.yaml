# Gymnasium's FrozenLake-v1, 4x4, slippery: the robot goes where it heads, or to either side at
# right angles, each with probability 1/3 (slip 2/3, sideways); a heading into the edge leaves it
# where it is. The holes end the trip with 0, the goal (bottom right) pays 1, moves cost nothing.
# With no living penalty the discount must be below 1 to prefer short routes:
#
#   qroute train layouts/frozen-lake-4x4.yaml --method value-iteration --gamma 0.9
#
#   S . . .        S is the start (r0c0), G the goal (r3c3), the holes r1c1 r1c3 r2c3 r3c0
#   . H . H
#   . . . H
#   H . . G
name: frozen-lake-4x4
grid: |
  ....
  ....
  ....
  ....
stations: {Start: [0, 0], Goal: [3, 3]}
actions: compass
slip: 2/3
slip_to: sides
hazards: {r1c1: 0, r1c3: 0, r2c3: 0, r3c0: 0}
priorities: {Goal: 1}
rewards: {scheme: living-penalty, goal: 1, living_penalty: 0}
