"""The bring-up's commands: each parses its command line into a typed spec, calls the API, prints."""
