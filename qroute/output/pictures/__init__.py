"""Pictures to keep and share (PNG or SVG): grid maps with values, routes, policies and visits;
graph layouts; learning curves. ``draw`` holds one call per command; matplotlib is imported only
inside the functions that draw."""
