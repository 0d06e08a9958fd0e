# A small grid warehouse: 48 floor cells, three shelf columns, and a one-way aisle.
#   .  floor       #  shelving        >  one-way floor: robots leave it eastwards only
# Cells are named r<row>c<column> from the top-left (r0c0); stations name a few of them.
name: small-warehouse
grid: |
  ............
  .###.###.##.
  .###.###.##.
  >>>>>>>>>>>.
  .###.###.##.
  ............
stations:
  Dock: [5, 0]
  Packing: [0, 11]
  Charger: [5, 11]
priorities:
  Packing: 999
