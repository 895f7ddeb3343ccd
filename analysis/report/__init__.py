"""The readable report (Markdown and HTML) and its sections."""
