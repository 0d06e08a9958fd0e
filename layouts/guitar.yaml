# The guitar factory warehouse of the classic Q-learning tutorial.
# Nine part locations on a 3 x 3 floor, low walls between some of them:
#
#   L1 L2 L3
#   L4 L5 L6
#   L7 L8 L9
#
# L6 holds the body wood, the top-priority part: it is where `qroute route` goes by default.
name: guitar-factory
locations: [L1, L2, L3, L4, L5, L6, L7, L8, L9]
adjacency:            # two-way moves
  L1: [L2]
  L2: [L3, L5]
  L3: [L6]
  L4: [L7]
  L5: [L8]
  L7: [L8]
  L8: [L9]
priorities:
  L6: 999
rewards:
  move: 1             # every allowed move
  goal: 999           # staying at the destination
positions:            # where each location stands on the floor plan ([x, y], y upward), for pictures
  L1: [0, 2]
  L2: [1, 2]
  L3: [2, 2]
  L4: [0, 1]
  L5: [1, 1]
  L6: [2, 1]
  L7: [0, 0]
  L8: [1, 0]
  L9: [2, 0]
