"""The trained model and its file store.

``trained.Model`` is what training produces and every other command reads, goal by goal;
``store`` is its file format and its safe saves; ``location`` says where it lives by default (kept
free of heavy imports: the command line's help text uses it)."""
