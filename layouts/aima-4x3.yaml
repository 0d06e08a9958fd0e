# Russell & Norvig's 4x3 world (AIMA, chapter 17): the robot goes where it heads with probability
# 0.8 and slips to each side, at right angles, with 0.1; a heading into the wall or the edge leaves
# it where it is. The +1 cell is the destination, the -1 cell a hazard, every move costs 0.04, and
# nothing is discounted. The wall is at column 2, row 2 in the book's coordinates (from the bottom
# left, 1-based): r1c1 here.
#
#   qroute train layouts/aima-4x3.yaml --method value-iteration && qroute show-values
name: aima-4x3
grid: |
  ....
  .#..
  ....
actions: compass
slip: 0.2
slip_to: sides
hazards: {r1c3: -1}
priorities: {r0c3: 1}
rewards: {scheme: living-penalty, goal: 1, living_penalty: 0.04}
