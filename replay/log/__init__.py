"""The traverse log on disk: manifest, reader and writer (format in docs/log-format.md)."""
