"""HTML comparison report (Jinja2 templates and matplotlib figures)."""
