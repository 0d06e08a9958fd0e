from qroute.cli import main  # (qroute/__init__.py made a Ctrl-C during these imports one line)

main()
