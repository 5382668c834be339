from popup_cli.cli import main

main()
