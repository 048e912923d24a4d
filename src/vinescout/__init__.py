"""vinescout."""
