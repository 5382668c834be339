"""One module per subcommand; each is a thin adapter over library functions."""
