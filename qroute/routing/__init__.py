"""What a trained model answers: a route from a start to a goal (with stops on the way), routes
for many pairs at once, and the pair files that ask for them."""
