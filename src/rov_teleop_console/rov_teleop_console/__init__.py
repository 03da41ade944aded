"""The operator console: what the pilot sees, in a browser."""
