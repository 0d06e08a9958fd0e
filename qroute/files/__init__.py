"""Reading a user's input files without trusting them, and writing output files without ever
destroying a model, a layout or another input."""
