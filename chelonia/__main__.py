from chelonia.cli import main

main()
