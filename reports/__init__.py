"""Tables (Markdown, CSV, LaTeX) and figures (PNG, PDF) from results files."""
