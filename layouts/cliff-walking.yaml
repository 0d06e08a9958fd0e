# The cliff-walking world of Sutton & Barto (example 6.6) and Gymnasium's CliffWalking-v0: 4 x 12,
# start at the bottom left, goal at the bottom right, the cells between them a cliff. Stepping off
# the edge pays -100 and ends the trip; every move costs 1; no discount, no slip.
#
#   qroute train layouts/cliff-walking.yaml --goal Goal                       (Q-learning: along the edge)
#   qroute train layouts/cliff-walking.yaml --goal Goal --method sarsa --epsilon 0.1 --decay 1   (the safer path)
#   qroute route Start Goal --map
name: cliff-walking
grid: |
  ............
  ............
  ............
  ............
stations: {Start: [3, 0], Goal: [3, 11]}
actions: compass
hazards: {r3c1: -100, r3c2: -100, r3c3: -100, r3c4: -100, r3c5: -100, r3c6: -100, r3c7: -100, r3c8: -100, r3c9: -100, r3c10: -100}
priorities: {Goal: 0}
rewards: {scheme: living-penalty, goal: 0, living_penalty: 1}
