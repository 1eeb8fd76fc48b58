from explog.cli import main

main()
