"""Curation of the clip store: motion classes, rejection rules, mirroring, command labels."""
