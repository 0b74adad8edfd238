"""Commands: each parses its command line, calls the package's API and prints."""
