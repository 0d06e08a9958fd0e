from qroute.cli import main

main()
