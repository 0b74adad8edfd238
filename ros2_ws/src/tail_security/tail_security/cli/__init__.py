"""The package's commands (thin: parse, call the API, print)."""
